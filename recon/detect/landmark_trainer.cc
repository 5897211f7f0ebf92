#include "recon/detect/landmark_trainer.h"

#include <dlib/image_processing.h>
#include <dlib/image_transforms.h>
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "recon/detect/dlib_frame.h"

namespace facerig::recon {
namespace fs = std::filesystem;

Status LandmarkTrainOptions::Check() const {
  if (cascade_depth < 1 || tree_depth < 1 || tree_depth > 10 || trees_per_level < 1) {
    return MakeError(ErrorCode::kInvalidArgument, "cascade_depth, trees_per_level >= 1 and tree_depth in 1..10");
  }
  if (!(nu > 0 && nu <= 1)) return MakeError(ErrorCode::kInvalidArgument, "nu must be in (0, 1]");
  if (oversampling < 1 || feature_pool_size < 2) {
    return MakeError(ErrorCode::kInvalidArgument, "oversampling >= 1 and feature_pool_size >= 2");
  }
  if (!(held_out_fraction >= 0 && held_out_fraction < 1)) {
    return MakeError(ErrorCode::kInvalidArgument, "held_out_fraction must be in [0, 1)");
  }
  return detect.Check();
}

int MirroredPoint(int i) {
  // Pairs (left, right) of the Multi-PIE 68-point layout; every other point is on the midline.
  static const int kPairs[][2] = {{0, 16},  {1, 15},  {2, 14},  {3, 13},  {4, 12},  {5, 11},  {6, 10},  {7, 9},
                                  {17, 26}, {18, 25}, {19, 24}, {20, 23}, {21, 22}, {31, 35}, {32, 34}, {36, 45},
                                  {37, 44}, {38, 43}, {39, 42}, {40, 47}, {41, 46}, {48, 54}, {49, 53}, {50, 52},
                                  {55, 59}, {56, 58}, {60, 64}, {61, 63}, {65, 67}};
  for (const auto& p : kPairs) {
    if (p[0] == i) return p[1];
    if (p[1] == i) return p[0];
  }
  return i;
}

namespace {
double InterOcular(const FacePoints& p) { return (p.row(36) - p.row(45)).norm(); }

void AddErrors(const FacePoints& pred, const FacePoints& truth, std::vector<double>* px, double* iod_sum) {
  double sum = 0;
  for (int i = 0; i < kNumFacePoints; ++i) {
    const double e = (pred.row(i) - truth.row(i)).norm();
    px->push_back(e);
    sum += e;
  }
  *iod_sum += sum / kNumFacePoints / std::max(InterOcular(truth), 1e-9);
}

LandmarkErrors Summarize(std::vector<double> px, double iod_sum, int faces) {
  LandmarkErrors e;
  e.faces = faces;
  if (faces == 0) return e;
  double s = 0;
  for (double v : px) s += v;
  e.mean_px = s / px.size();
  e.mean_iod = iod_sum / faces;
  std::sort(px.begin(), px.end());
  e.p95_px = px[std::min(px.size() - 1, static_cast<size_t>(0.95 * px.size()))];
  return e;
}
}  // namespace

LandmarkErrors EvaluateLandmarks(const FaceLandmarker& model, const std::vector<LandmarkSample>& samples,
                                 const DetectOptions& options, int* no_face) {
  std::vector<double> px;
  double iod = 0;
  int faces = 0, missed = 0;
  for (const auto& s : samples) {
    auto f = model.Detect(s.image, options);
    if (!f.ok()) {
      ++missed;
      continue;
    }
    AddErrors(f->points, s.points, &px, &iod);
    ++faces;
  }
  if (no_face) *no_face = missed;
  return Summarize(std::move(px), iod, faces);
}

Result<LandmarkTrainReport> TrainLandmarkModel(const std::vector<LandmarkSample>& samples,
                                               const LandmarkTrainOptions& options, const fs::path& out_model) {
  FR_RETURN_IF_ERROR(options.Check());
  const auto t0 = std::chrono::steady_clock::now();
  LandmarkTrainReport rep;
  rep.samples = static_cast<int>(samples.size());
  // Held-out subjects.
  std::vector<std::string> groups;
  for (const auto& s : samples) {
    if (std::find(groups.begin(), groups.end(), s.group) == groups.end()) groups.push_back(s.group);
  }
  std::set<std::string> held;
  if (groups.size() >= 2 && options.held_out_fraction > 0) {
    std::mt19937_64 rng(options.seed);
    std::shuffle(groups.begin(), groups.end(), rng);
    const size_t n = std::max<size_t>(1, static_cast<size_t>(options.held_out_fraction * groups.size()));
    held.insert(groups.begin(), groups.begin() + std::min(n, groups.size() - 1));
  }
  rep.held_out_groups.assign(held.begin(), held.end());
  // The training boxes come from the detector the pipeline runs (no model file needed for it).
  const FaceDetector detector;
  dlib::array<dlib::array2d<unsigned char>> images;
  std::vector<std::vector<dlib::full_object_detection>> shapes;
  std::vector<const LandmarkSample*> train, test;
  for (const auto& s : samples) {
    if (held.count(s.group)) {
      test.push_back(&s);
      continue;
    }
    const auto faces = detector.Detect(s.image, options.detect);
    if (faces.empty()) {
      ++rep.no_face;
      continue;
    }
    const FaceBox& box = faces[0].first;
    // The box must hold the face: drop detections of something else (true nose tip outside).
    const Eigen::Vector2d nose = s.points.row(30).transpose();
    if (nose.x() < box.x0 || nose.x() > box.x1 || nose.y() < box.y0 || nose.y() > box.y1) {
      ++rep.no_face;
      continue;
    }
    detect_internal::DlibCrop d = detect_internal::MakeDlibCrop(s.image, box);
    std::vector<dlib::point> parts;
    for (int i = 0; i < kNumFacePoints; ++i) {
      const Eigen::Vector2d q = d.crop.ToCrop(s.points.row(i).transpose());
      parts.emplace_back(std::lround(q.x() - 0.5), std::lround(q.y() - 0.5));
    }
    if (options.mirror) {
      // The crop mirrored about its vertical centre line: x -> W - 1 - x in dlib's pixel-centre
      // coordinates, point i taking the role of its mirror image.
      dlib::array2d<unsigned char> flipped;
      dlib::flip_image_left_right(d.image, flipped);
      const long W = static_cast<long>(d.image.nc());
      std::vector<dlib::point> mparts(kNumFacePoints);
      for (int i = 0; i < kNumFacePoints; ++i)
        mparts[MirroredPoint(i)] = dlib::point(W - 1 - parts[i].x(), parts[i].y());
      const dlib::rectangle mbox(W - 1 - d.box.right(), d.box.top(), W - 1 - d.box.left(), d.box.bottom());
      shapes.push_back({dlib::full_object_detection(mbox, mparts)});
      images.push_back(std::move(flipped));
    }
    shapes.push_back({dlib::full_object_detection(d.box, parts)});
    images.push_back(std::move(d.image));
    train.push_back(&s);
  }
  if (train.size() < 4) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("train-landmarks: only {} usable training faces of {} views ({} without a detected face)",
                                 train.size(), samples.size(), rep.no_face));
  }
  dlib::shape_predictor_trainer trainer;
  trainer.set_cascade_depth(options.cascade_depth);
  trainer.set_tree_depth(options.tree_depth);
  trainer.set_num_trees_per_cascade_level(options.trees_per_level);
  trainer.set_nu(options.nu);
  trainer.set_oversampling_amount(options.oversampling);
  trainer.set_feature_pool_size(options.feature_pool_size);
  trainer.set_random_seed(std::to_string(options.seed));
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  trainer.set_num_threads(options.threads > 0 ? options.threads : hw);
  trainer.be_quiet();
  dlib::shape_predictor sp;
  try {
    sp = trainer.train(images, shapes);
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kInternal, fmt::format("train-landmarks: dlib: {}", e.what()));
  }
  std::ostringstream bytes;
  dlib::serialize(sp, bytes);
  FR_RETURN_IF_ERROR(AtomicWriteFile(out_model, bytes.str()));
  FR_ASSIGN_OR_RETURN(auto model, FaceLandmarker::Load(out_model));
  std::vector<LandmarkSample> tr, te;
  for (const auto* s : train) tr.push_back(*s);
  for (const auto* s : test) te.push_back(*s);
  rep.train = EvaluateLandmarks(model, tr, options.detect);
  int missed = 0;
  rep.held_out = EvaluateLandmarks(model, te, options.detect, &missed);
  rep.no_face += missed;
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

Result<std::vector<LandmarkSample>> ReadRenderedViews(const fs::path& dir, const std::vector<std::string>& prefixes) {
  auto cams = ReadParamsJson(dir / "truth/params.json");
  if (!cams.ok()) return cams.error().WithContext(dir.string());
  auto l2 = ReadFile(dir / "truth/landmarks2d.json");
  if (!l2.ok()) return l2.error().WithContext(dir.string());
  auto tj = ReadFile(dir / "truth/truth.json");
  if (!tj.ok()) return tj.error().WithContext(dir.string());
  nlohmann::json views, truth;
  try {
    views = nlohmann::json::parse(*l2).at("views");
    truth = nlohmann::json::parse(*tj);
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: bad ground-truth json ({})", dir.string(), e.what()));
  }
  std::map<std::string, int> index_of_serial;
  for (const auto& c : *cams) index_of_serial[c.serial] = c.index;
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir / "images", ec)) {
    std::string position, serial;
    if (ParseImageName(e.path(), &position, &serial)) files.push_back(e.path());
  }
  if (ec) return MakeError(ErrorCode::kNotFound, fmt::format("{}: {}", (dir / "images").string(), ec.message()));
  std::sort(files.begin(), files.end());
  std::vector<LandmarkSample> out;
  for (const auto& f : files) {
    std::string position, serial;
    ParseImageName(f, &position, &serial);
    if (!PositionChosen(position, prefixes)) continue;
    auto it = index_of_serial.find(serial);
    const std::string key = it == index_of_serial.end() ? "" : std::to_string(it->second);
    if (key.empty() || !views.contains(key) || views[key].size() != kNumFacePoints) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: no landmarks for camera {}", f.string(), serial));
    }
    FR_ASSIGN_OR_RETURN(auto bytes, ReadFile(f));
    int w = 0, h = 0;
    auto rgb = DecodeJpegRgb(bytes, &w, &h);
    if (!rgb.ok()) return rgb.error().WithContext(f.string());
    LandmarkSample s;
    s.image = ToGray(*rgb, w, h);
    const RigCamera& cam = (*cams)[static_cast<size_t>(it->second)];
    const double k = cam.width > 0 ? double(w) / cam.width : 1.0;  // images may be smaller than the calibration
    for (int i = 0; i < kNumFacePoints; ++i) {
      s.points(i, 0) = views[key][i][0].get<double>() * k;
      s.points(i, 1) = views[key][i][1].get<double>() * k;
    }
    s.group = truth.value("subject", dir.filename().string());
    s.name = (dir.filename() / f.filename()).string();
    out.push_back(std::move(s));
  }
  if (out.empty()) return MakeError(ErrorCode::kNotFound, fmt::format("{}: no matching views", dir.string()));
  return out;
}

}  // namespace facerig::recon
