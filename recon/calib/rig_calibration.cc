#include "recon/calib/rig_calibration.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <thread>

#include "common/base/log.h"
#include "common/base/stats.h"
#include "common/base/time.h"
#include "common/camera/rig_design.h"
#include "common/camera/rig_io.h"
#include "common/db/sqlite.h"
#include "common/fs/atomic_file.h"
#include "common/jpeg/jpeg_file.h"
#include "common/session/layout.h"
#include "recon/calib/camera_check.h"
#include "recon/calib/sparse_model.h"
#include "recon/mvs/colmap_runner.h"
#include "recon/register/similarity.h"

namespace facerig::recon {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
constexpr double kPi = 3.14159265358979323846;

std::shared_ptr<spdlog::logger> Log() { return Logger("recon.calib"); }

// Sphere through points: from the centroid and the median distance to it, Gauss-Newton on the
// geometric distance | |x - c| - r |, with points beyond 3 x the median residual dropped.
struct SphereFit {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0, rms = 0;
  int inliers = 0;
};
SphereFit FitSphere(const std::vector<Eigen::Vector3d>& pts) {
  SphereFit f;
  if (pts.size() < 10) return f;
  // Start at the centroid and the median distance to it (the points cover most of the sphere; an
  // algebraic fit is ill-conditioned far from the origin and was seen to land at 14 x the radius).
  for (const auto& p : pts) f.center += p / static_cast<double>(pts.size());
  std::vector<double> dist;
  for (const auto& p : pts) dist.push_back((p - f.center).norm());
  f.radius = UpperMedian(dist);
  for (int it = 0; it < 20; ++it) {
    std::vector<double> res;
    for (const auto& p : pts) res.push_back(std::abs((p - f.center).norm() - f.radius));
    double thr = 3 * UpperMedian(res) + 1e-12;
    Eigen::Matrix4d JtJ = Eigen::Matrix4d::Zero();
    Eigen::Vector4d Jtr = Eigen::Vector4d::Zero();
    double ss = 0;
    int n = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      if (res[i] > thr) continue;
      Eigen::Vector3d d = pts[i] - f.center;
      double nd = d.norm();
      if (nd == 0) continue;
      double r = nd - f.radius;
      Eigen::Vector4d J;
      J << -d / nd, -1;
      JtJ += J * J.transpose();
      Jtr += J * r;
      ss += r * r;
      ++n;
    }
    Eigen::Vector4d step = JtJ.ldlt().solve(-Jtr);
    f.center += step.head<3>();
    f.radius += step(3);
    f.rms = std::sqrt(ss / std::max(1, n));
    f.inliers = n;
    if (step.norm() < 1e-9 * f.radius) break;
  }
  return f;
}

// RigCamera in the rig frame from a COLMAP camera, for X_rig = s R X_model + t:
// x_cam (mm) = s (Rc X_model + tc) = Rc R^T (X_rig - t) + s tc.
RigCamera ToRigFrame(const RigCamera& c, const Similarity& g) {
  RigCamera out = c;
  out.R = c.R * g.R.transpose();
  out.t = -out.R * g.t + g.scale * c.t;
  return out;
}

Eigen::MatrixXd Centers(const std::vector<RigCamera>& cams) {
  Eigen::MatrixXd C(cams.size(), 3);
  for (size_t i = 0; i < cams.size(); ++i) C.row(static_cast<Eigen::Index>(i)) = cams[i].Center().transpose();
  return C;
}
}  // namespace

Status CalibrateOptions::Check() const {
  if (colmap.empty()) return MakeError(ErrorCode::kInvalidArgument, "calibrate: --colmap must name an executable");
  if (threads < 0) return MakeError(ErrorCode::kInvalidArgument, "calibrate: --threads must be >= 0");
  if (!(moved_mm > 0) || !(moved_deg > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "calibrate: --moved-mm and --moved-deg must be > 0");
  }
  if (!(max_focal_deviation > 0))
    return MakeError(ErrorCode::kInvalidArgument, "calibrate: --max-focal-deviation must be > 0");
  if (!(max_median_reproj_px > 0))
    return MakeError(ErrorCode::kInvalidArgument, "calibrate: --max-reproj-px must be > 0");
  return OkStatus();
}

std::vector<RigCamera> RigCalibration::Cameras() const {
  std::vector<RigCamera> out;
  for (const auto& c : cameras) out.push_back(c.camera);
  return out;
}

json RigCalibration::ToJson() const {
  json cams = json::array();
  for (const auto& c : cameras) {
    Eigen::Vector3d ctr = c.camera.Center();
    cams.push_back({{"position", c.camera.name},
                    {"serial", c.camera.serial},
                    {"reproj_px", c.reproj_px},
                    {"observations", c.observations},
                    {"center_mm", {ctr.x(), ctr.y(), ctr.z()}},
                    {"fx", c.camera.fx},
                    {"fy", c.camera.fy},
                    {"cx", c.camera.cx},
                    {"cy", c.camera.cy},
                    {"distortion", {c.camera.k1, c.camera.k2, c.camera.p1, c.camera.p2, c.camera.k3}},
                    {"design_offset_mm", c.design_offset_mm},
                    {"focal_vs_design", c.focal_vs_design},
                    {"placement_spread_mm", c.placement_spread_mm},
                    {"design_angle_deg", c.design_angle_deg},
                    {"moved_mm", c.moved_mm},
                    {"moved_deg", c.moved_deg},
                    {"moved_sd_mm", c.moved_sd_mm},
                    {"moved_sd_deg", c.moved_sd_deg},
                    {"moved_residual_px", c.moved_residual_px},
                    {"moved_image_motion_px", c.moved_motion_px},
                    {"moved_threshold_px", c.moved_threshold_px},
                    {"moved_points", c.moved_points},
                    {"moved", c.moved}});
  }
  return {{"cameras", cams},
          {"registered", cameras.size()},
          {"missing", missing},
          {"median_reproj_px", median_reproj_px},
          {"points", points},
          {"placements", placements},
          {"placement_spread_mm", placement_spread_mm},
          {"scale_source", scale_source},
          {"target_radius_fit_mm", target_radius_fit},
          {"target_fit_rms_mm", target_fit_rms_mm},
          {"target_over_design_scale", nominal_scale_ratio},
          {"moved", moved},
          {"rig_bundle_adjusted", rig_bundle_adjusted},
          {"step_seconds", step_seconds},
          {"seconds", seconds}};
}

Result<std::vector<RigCamera>> DesignCameras(const RigSpec& rig) {
  std::vector<RigCamera> out;
  for (const auto& spec : rig.cameras) {
    auto d = DesignCamera(rig, spec);
    if (!d) {
      return MakeError(ErrorCode::kFailedPrecondition,
                       fmt::format("rig file: camera {} has no \"nominal\" pose or its model '{}' no lens_mm / "
                                   "sensor_width_mm; the calibration takes its frame and focal lengths from the design",
                                   spec.position, spec.model));
    }
    out.push_back(*d);
  }
  return out;
}

std::optional<Similarity> FitCameraCentres(const std::vector<RigCamera>& from, const std::vector<RigCamera>& to,
                                           bool with_scale, double robust_floor_mm,
                                           std::vector<std::pair<const RigCamera*, const RigCamera*>>* pairs) {
  std::vector<std::pair<const RigCamera*, const RigCamera*>> matched;
  for (const auto& f : from) {
    auto it = std::find_if(to.begin(), to.end(), [&](const RigCamera& t) { return t.serial == f.serial; });
    if (it != to.end()) matched.emplace_back(&f, &*it);
  }
  if (pairs) *pairs = matched;
  if (matched.size() < 3) return std::nullopt;
  Eigen::MatrixXd A(matched.size(), 3), B(matched.size(), 3);
  for (size_t i = 0; i < matched.size(); ++i) {
    A.row(static_cast<Eigen::Index>(i)) = matched[i].first->Center().transpose();
    B.row(static_cast<Eigen::Index>(i)) = matched[i].second->Center().transpose();
  }
  return robust_floor_mm >= 0 ? FitSimilarityRobust(A, B, {}, robust_floor_mm, nullptr, with_scale)
                              : FitSimilarity(A, B, {}, with_scale);
}

namespace {
// The mean of rotations (chordal L2: the SO(3) projection of their sum).
Eigen::Matrix3d MeanRotation(const std::vector<Eigen::Matrix3d>& Rs) {
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (const auto& R : Rs) sum += R;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) {
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = -1;
    R = svd.matrixU() * D * svd.matrixV().transpose();
  }
  return R;
}

// A body's folder in the workspace's images/ ("<position>_<serial>"): its COLMAP camera's image prefix.
std::string BodyFolder(const RigCamera& d) {
  const std::string n = ImageName(d);
  return n.substr(0, n.size() - 4);
}

std::string PlacementImageName(const RigCamera& d, int placement) {
  return fmt::format("{}/p{}.jpg", BodyFolder(d), placement);
}

// Sets the COLMAP camera of every image whose body has its own intrinsics (scaled to the image's
// size) in COLMAP's database: cameras.params = fx fy cx cy k1 k2 p1 p2 (OPENCV, float64), with a
// trusted prior focal length. COLMAP's pixel convention is RigCamera's (corner origin).
Status SetBodyIntrinsics(const fs::path& db_path, const std::map<std::string, std::string>& serial_of_image,
                         const std::map<std::string, RigCamera>& intrinsics, int* set) {
  *set = 0;
  if (intrinsics.empty()) return OkStatus();
  Database::Options dbo;
  dbo.wal = false;  // COLMAP's file
  FR_ASSIGN_OR_RETURN(Database db, Database::Open(db_path, dbo));
  FR_ASSIGN_OR_RETURN(Statement q, db.Prepare("SELECT i.name, c.camera_id, c.width, c.height FROM images i "
                                              "JOIN cameras c ON c.camera_id = i.camera_id"));
  std::map<int64_t, std::array<double, 8>> params;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, q.Step());
    if (!row) break;
    auto s = serial_of_image.find(q.ColumnText(0));
    if (s == serial_of_image.end()) continue;
    auto k = intrinsics.find(s->second);
    if (k == intrinsics.end()) continue;
    const RigCamera& c = k->second;
    const double sx = static_cast<double>(q.ColumnInt(2)) / c.width,
                 sy = static_cast<double>(q.ColumnInt(3)) / c.height;
    params[q.ColumnInt(1)] = {c.fx * sx, c.fy * sy, c.cx * sx, c.cy * sy, c.k1, c.k2, c.p1, c.p2};
  }
  Transaction tx(db);
  FR_RETURN_IF_ERROR(tx.begun());
  FR_ASSIGN_OR_RETURN(Statement u,
                      db.Prepare("UPDATE cameras SET params = ?, prior_focal_length = 1 WHERE camera_id = ?"));
  for (const auto& [id, p] : params) {
    u.Reset();
    u.BindBlob(1, p.data(), sizeof(double) * p.size()).Bind(2, id);
    FR_RETURN_IF_ERROR(u.Run());
    ++*set;
  }
  return tx.Commit();
}
}  // namespace

Result<RigCalibration> CalibrateRig(const RigSpec& rig, const std::vector<TargetPhoto>& photos, const fs::path& ws,
                                    const CalibrateOptions& o, const std::vector<RigCamera>* previous) {
  FR_RETURN_IF_ERROR(o.Check());
  Stopwatch total;
  FR_ASSIGN_OR_RETURN(std::vector<RigCamera> design, DesignCameras(rig));
  RigCalibration out;
  std::error_code ec;
  fs::remove_all(ws / "images", ec);
  fs::remove_all(ws / "sparse", ec);
  fs::remove(ws / "database.db", ec);
  fs::remove(session::Layout::CamerasFile(ws), ec);  // a refused run must not leave an earlier result behind
  fs::create_directories(ws / "images", ec);
  fs::create_directories(ws / "logs", ec);
  if (ec) return MakeError(ErrorCode::kUnavailable, fmt::format("calibrate: {}: {}", ws.string(), ec.message()));

  // 1. The photos: images/<position>_<serial>/p<placement>.jpg (one COLMAP camera per body: its
  // intrinsics are shared by its photos of every placement), grouped by camera model.
  struct Shot {
    const RigCamera* design;
    int placement;
  };
  std::map<std::string, std::vector<std::string>> by_model;  // model -> image names
  std::map<std::string, std::pair<int, int>> size_of_model;
  std::map<std::string, Shot> shot_of;  // image name -> body and placement
  std::set<int> placements;
  for (const auto& p : photos) {
    auto it = std::find_if(design.begin(), design.end(), [&](const RigCamera& d) { return d.serial == p.serial; });
    if (it == design.end()) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("calibrate: photo {} is of body {} which the rig file does not list", p.file.string(), p.serial));
    }
    if (p.placement < 0) return MakeError(ErrorCode::kInvalidArgument, "calibrate: a placement number is negative");
    FR_ASSIGN_OR_RETURN(std::string bytes, ReadFile(p.file));
    auto info = CheckJpeg(bytes);
    if (!info.ok())
      return info.error().WithContext(fmt::format("calibrate: photo {} ({})", p.file.string(), p.position));
    std::string name = PlacementImageName(*it, p.placement);
    if (shot_of.count(name)) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("calibrate: two photos of {} ({}) in placement {}",
                                                                p.position, p.serial, p.placement));
    }
    fs::create_directories((ws / "images" / name).parent_path(), ec);
    FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "images" / name, bytes));
    shot_of[name] = {&*it, p.placement};
    placements.insert(p.placement);
    auto [sz, fresh] = size_of_model.emplace(it->model, std::make_pair(info->width, info->height));
    if (!fresh && sz->second != std::make_pair(info->width, info->height)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("calibrate: photos of {} bodies differ in size", it->model));
    }
    by_model[it->model].push_back(name);
  }
  if (shot_of.size() < 3) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate: {} photos; at least 3 are needed", shot_of.size()));
  }
  out.placements = static_cast<int>(placements.size());
  const int threads = o.threads > 0 ? o.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const std::string db = (ws / "database.db").string(), images = (ws / "images").string();
  auto run = [&](const std::string& label, ColmapStep step) -> Status {
    auto r = RunColmap(o.colmap, step, ws / "logs" / (label + ".log"));
    if (!r.ok()) return r.error().WithContext("calibrate: " + label);
    out.step_seconds[step.command] += r->seconds;
    Log()->info("calibrate: {} in {:.1f} s", label, r->seconds);
    return OkStatus();
  };

  // 2. Features, per camera model with its nominal intrinsics at the photos' scale.
  int group = 0;
  for (const auto& [model, names] : by_model) {
    const RigCamera& d = *shot_of.at(names.front()).design;
    auto [w, h] = size_of_model.at(model);
    double f = d.fx * w / d.width;
    std::string label = fmt::format("feature_extractor_{}", group++);
    fs::path list = ws / (label + "_images.txt");
    std::string text;
    for (const auto& n : names) text += n + "\n";
    FR_RETURN_IF_ERROR(AtomicWriteFile(list, text));
    FR_RETURN_IF_ERROR(
        run(label, {"feature_extractor",
                    {"--database_path", db, "--image_path", images, "--image_list_path", list.string(),
                     "--ImageReader.camera_model", "OPENCV", "--ImageReader.single_camera", "0",
                     "--ImageReader.single_camera_per_folder", "1", "--ImageReader.camera_params",
                     fmt::format("{:.4f},{:.4f},{:.4f},{:.4f},0,0,0,0", f, f, 0.5 * w, 0.5 * h),
                     "--SiftExtraction.use_gpu", "0", "--SiftExtraction.num_threads", std::to_string(threads)}}));
  }
  {
    std::map<std::string, std::string> serial_of_image;
    for (const auto& [name, shot] : shot_of) serial_of_image[name] = shot.design->serial;
    int set = 0;
    if (Status st = SetBodyIntrinsics(db, serial_of_image, o.intrinsics, &set); !st.ok()) {
      return st.error().WithContext("calibrate: the bodies' intrinsics into " + db);
    }
    if (!o.intrinsics.empty()) Log()->info("calibrate: {} bodies hold their own intrinsics", set);
  }
  // 3. Matching of the pairs the design says overlap: within a placement, optical axes within
  // `pair_max_angle_deg`; across placements (the target moved and turned a little), within
  // `cross_pair_max_angle_deg`. Then incremental SfM with the intrinsics held (a two-view start cannot
  // tell focal length from distance), a global bundle adjustment (focal lengths only with
  // `refine_intrinsics`), then text.
  {
    std::string pairs;
    int n_pairs = 0;
    std::vector<std::pair<std::string, Shot>> named(shot_of.begin(), shot_of.end());
    const double cos_in = std::cos(o.pair_max_angle_deg * kPi / 180),
                 cos_x = std::cos(o.cross_pair_max_angle_deg * kPi / 180);
    for (size_t i = 0; i < named.size(); ++i) {
      for (size_t j = i + 1; j < named.size(); ++j) {
        const Shot &a = named[i].second, &b = named[j].second;
        double c = a.design->R.row(2).dot(b.design->R.row(2));
        if (c < (a.placement == b.placement ? cos_in : cos_x)) continue;
        pairs += named[i].first + " " + named[j].first + "\n";
        ++n_pairs;
      }
    }
    FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "pairs.txt", pairs));
    Log()->info("calibrate: {} photos of {} placement(s), {} image pairs to match", shot_of.size(), placements.size(),
                n_pairs);
  }
  FR_RETURN_IF_ERROR(run("matches_importer", {"matches_importer",
                                              {"--database_path", db, "--match_list_path", (ws / "pairs.txt").string(),
                                               "--match_type", "pairs", "--SiftMatching.use_gpu", "0",
                                               "--SiftMatching.num_threads", std::to_string(threads)}}));
  fs::create_directories(ws / "sparse" / "mapper", ec);
  FR_RETURN_IF_ERROR(run(
      "mapper",
      {"mapper",
       {"--database_path", db, "--image_path", images, "--output_path", (ws / "sparse" / "mapper").string(),
        "--Mapper.multiple_models", "0", "--Mapper.ba_refine_focal_length", "0", "--Mapper.ba_refine_principal_point",
        "0", "--Mapper.ba_refine_extra_params", "0", "--Mapper.num_threads", std::to_string(threads)}}));
  fs::path model0 = ws / "sparse" / "mapper" / "0";
  if (!fs::exists(model0 / "cameras.bin")) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate: colmap mapper reconstructed nothing (log {}); are the photos of the "
                                 "calibration target (rigctl calibrate-rig)?",
                                 (ws / "logs" / "mapper.log").string()));
  }
  fs::create_directories(ws / "sparse" / "ba", ec);
  FR_RETURN_IF_ERROR(run("bundle_adjuster",
                         {"bundle_adjuster",
                          {"--input_path", model0.string(), "--output_path", (ws / "sparse" / "ba").string(),
                           "--BundleAdjustment.refine_focal_length", o.refine_intrinsics ? "1" : "0",
                           "--BundleAdjustment.refine_principal_point", "0", "--BundleAdjustment.refine_extra_params",
                           "0", "--BundleAdjustment.max_num_iterations", "200"}}));
  fs::create_directories(ws / "sparse" / "txt", ec);
  FR_RETURN_IF_ERROR(run("model_converter", {"model_converter",
                                             {"--input_path", (ws / "sparse" / "ba").string(), "--output_path",
                                              (ws / "sparse" / "txt").string(), "--output_type", "TXT"}}));
  FR_ASSIGN_OR_RETURN(SparseModel sm, ReadSparseModel(ws / "sparse" / "txt"));
  // With several placements: one rig for all of them (the bodies' poses relative to each other are
  // shared by every placement's photos), `colmap rig_bundle_adjuster`.
  if (placements.size() > 1 && o.rig_bundle_adjustment) {
    std::map<std::string, std::pair<int, std::set<int>>> body;  // "<position>_<serial>/" -> camera id, placements
    for (const auto& im : sm.images) {
      auto it = shot_of.find(im.name);
      if (it == shot_of.end()) continue;
      const std::string prefix = BodyFolder(*it->second.design) + "/";
      body[prefix].first = im.camera_id;
      body[prefix].second.insert(it->second.placement);
    }
    json cams = json::array();
    for (const auto& [prefix, b] : body) {
      // Only bodies registered in every placement: COLMAP 3.8 expects each snapshot whole.
      if (b.second.size() == placements.size()) cams.push_back({{"camera_id", b.first}, {"image_prefix", prefix}});
    }
    if (cams.size() >= 3) {
      json config = json::array({{{"ref_camera_id", cams[0]["camera_id"]}, {"cameras", cams}}});
      FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "sparse" / "rig_config.json", config.dump(1) + "\n"));
      fs::create_directories(ws / "sparse" / "rig_ba", ec);
      Status rba =
          run("rig_bundle_adjuster",
              {"rig_bundle_adjuster",
               {"--input_path", (ws / "sparse" / "ba").string(), "--output_path", (ws / "sparse" / "rig_ba").string(),
                "--rig_config_path", (ws / "sparse" / "rig_config.json").string(), "--estimate_rig_relative_poses", "1",
                "--RigBundleAdjustment.refine_relative_poses", "1", "--BundleAdjustment.refine_focal_length", "0",
                "--BundleAdjustment.refine_principal_point", "0", "--BundleAdjustment.refine_extra_params", "0",
                "--BundleAdjustment.max_num_iterations", "200"}});
      if (rba.ok()) {
        fs::remove_all(ws / "sparse" / "txt", ec);
        fs::create_directories(ws / "sparse" / "txt", ec);
        FR_RETURN_IF_ERROR(
            run("model_converter_rig", {"model_converter",
                                        {"--input_path", (ws / "sparse" / "rig_ba").string(), "--output_path",
                                         (ws / "sparse" / "txt").string(), "--output_type", "TXT"}}));
        FR_ASSIGN_OR_RETURN(sm, ReadSparseModel(ws / "sparse" / "txt"));
        out.rig_bundle_adjusted = static_cast<int>(cams.size());
      } else {
        // The placements' own poses are still good: averaged below, as with --no-rig-bundle-adjustment.
        Log()->warn("calibrate: {}; each body's per-placement poses are averaged instead", rba.error().ToString());
      }
    } else {
      Log()->warn("calibrate: fewer than 3 bodies registered in every placement; no rig bundle adjustment");
    }
  }

  // Registered images per body and placement.
  std::map<int, std::map<int, const SparseImage*>> reg;  // body index -> placement -> image
  for (const auto& im : sm.images) {
    auto it = shot_of.find(im.name);
    if (it != shot_of.end()) reg[it->second.design->index][it->second.placement] = &im;
  }
  // The rig in the model frame: each placement's registered bodies rigidly onto the reference
  // placement's (the one with most bodies), then per body the mean pose over its placements.
  int ref = *placements.begin();
  {
    std::map<int, int> count;
    for (const auto& [body, per] : reg)
      for (const auto& [pl, im] : per) ++count[pl];
    for (const auto& [pl, n] : count)
      if (n > count[ref]) ref = pl;
  }
  std::map<int, Similarity> to_ref;  // placement -> rigid map of its camera centres onto ref's
  for (int pl : placements) {
    std::vector<Eigen::Vector3d> a, b;
    for (const auto& [body, per] : reg) {
      if (per.count(pl) && per.count(ref)) {
        a.push_back(per.at(pl)->camera.Center());
        b.push_back(per.at(ref)->camera.Center());
      }
    }
    if (a.size() < 3) continue;
    Eigen::MatrixXd A(a.size(), 3), B(b.size(), 3);
    for (size_t i = 0; i < a.size(); ++i) A.row(i) = a[i].transpose(), B.row(i) = b[i].transpose();
    to_ref[pl] = FitSimilarityRobust(A, B, {}, 0.0, nullptr, /*with_scale=*/false);
  }
  std::vector<RigCamera> cams_model;
  std::vector<double> spread;  // per body: rms of its placements' centres about their mean (model units)
  for (const RigCamera& d : design) {
    auto it = reg.find(d.index);
    if (it == reg.end()) {
      bool photographed =
          std::any_of(shot_of.begin(), shot_of.end(), [&](const auto& s) { return s.second.design == &d; });
      if (photographed) out.missing.push_back(d.name);
      continue;
    }
    std::vector<Eigen::Matrix3d> Rs;
    std::vector<Eigen::Vector3d> Cs;
    const SparseImage* any = nullptr;
    for (const auto& [pl, im] : it->second) {
      auto g = to_ref.find(pl);
      if (g == to_ref.end()) continue;
      // The pose moved with its placement onto the reference: centre g(C), rotation R g.R^T.
      Rs.push_back(im->camera.R * g->second.R.transpose());
      Cs.push_back(g->second.Apply(im->camera.Center()));
      any = im;
    }
    if (!any) {
      out.missing.push_back(d.name);
      continue;
    }
    RigCamera c = any->camera;  // intrinsics: shared by the body's photos
    c.index = d.index;
    c.name = d.name;
    c.serial = d.serial;
    c.model = d.model;
    c.R = MeanRotation(Rs);
    Eigen::Vector3d C = Eigen::Vector3d::Zero();
    for (const auto& x : Cs) C += x / static_cast<double>(Cs.size());
    c.t = -c.R * C;
    double ss = 0;
    for (const auto& x : Cs) ss += (x - C).squaredNorm();
    spread.push_back(Cs.size() > 1 ? std::sqrt(ss / static_cast<double>(Cs.size() - 1)) : 0.0);
    cams_model.push_back(c);
  }
  if (cams_model.size() < 3) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate: only {} cameras registered (log {})", cams_model.size(),
                                 (ws / "logs" / "mapper.log").string()));
  }
  out.points = static_cast<int>(sm.points.size());

  // 4. The gauge: design frame, target scale.
  Eigen::MatrixXd C_model = Centers(cams_model), C_design(cams_model.size(), 3);
  for (size_t i = 0; i < cams_model.size(); ++i) {
    C_design.row(static_cast<Eigen::Index>(i)) = design[cams_model[i].index].Center().transpose();
  }
  Similarity g = FitSimilarityRobust(C_model, C_design, {}, 30.0);
  // The target is fixed in the model frame (the rig moved around it between placements): its points
  // give the model's scale.
  std::vector<Eigen::Vector3d> pts;
  for (const auto& [id, X] : sm.points) pts.push_back(X);
  SphereFit sphere = FitSphere(pts);
  const double r_model = sphere.radius;
  if (rig.calibration_target.radius_mm > 0 && sphere.inliers >= 100 && r_model > 0) {
    double s_target = rig.calibration_target.radius_mm / r_model;
    out.scale_source = "target";
    out.nominal_scale_ratio = s_target / g.scale;
    // Refit rotation and translation onto the design with the scale fixed at the target's.
    Eigen::MatrixXd scaled = C_model * s_target;
    Similarity r = FitSimilarityRobust(scaled, C_design, {}, 30.0, nullptr, /*with_scale=*/false);
    g = Similarity{s_target, r.R, r.t};
    out.target_radius_fit = rig.calibration_target.radius_mm;
    out.target_fit_rms_mm = sphere.rms * s_target;
  } else {
    out.scale_source = "nominal";
    out.nominal_scale_ratio = 1;
    out.target_radius_fit = r_model * g.scale;
    out.target_fit_rms_mm = sphere.rms * g.scale;
    Log()->warn("calibrate: no target sphere fitted ({} inliers); the metric scale is the design's", sphere.inliers);
  }
  std::vector<double> spread_mm;
  for (double x : spread) spread_mm.push_back(x * g.scale);
  out.placement_spread_mm = UpperMedian(spread_mm);

  // 5. Cameras in the rig frame; reprojection errors of each photo with its own pose, through
  // RigCamera's model.
  std::vector<double> all_err;
  for (size_t i = 0; i < cams_model.size(); ++i) {
    CameraFit fit;
    fit.camera = ToRigFrame(cams_model[i], g);
    fit.placement_spread_mm = spread_mm[i];
    std::vector<double> err;
    for (const auto& [pl, im] : reg.at(cams_model[i].index)) {
      RigCamera own = im->camera;  // this photo's pose, model frame
      for (size_t k = 0; k < im->points2d.size(); ++k) {
        auto it = sm.points.find(im->point3d_ids[k]);
        if (it == sm.points.end()) continue;
        Eigen::Vector2d px;
        if (!own.Project(it->second, &px)) continue;
        err.push_back((px - im->points2d[k]).norm());
      }
    }
    fit.observations = static_cast<int>(err.size());
    all_err.insert(all_err.end(), err.begin(), err.end());
    fit.reproj_px = UpperMedian(err);
    const RigCamera& d = design[fit.camera.index];
    fit.design_offset_mm = (fit.camera.Center() - d.Center()).norm();
    fit.focal_vs_design = fit.camera.fx / (d.fx * fit.camera.width / d.width) - 1;
    fit.design_angle_deg = std::acos(std::clamp(fit.camera.R.row(2).dot(d.R.row(2)), -1.0, 1.0)) * 180 / kPi;
    out.cameras.push_back(fit);
  }
  out.median_reproj_px = UpperMedian(all_err);
  // 6. Against the previous calibration: this capture's tracks (per placement) through the previous
  // cameras (recon/calib/camera_check.h), each scaled to its body's photos.
  if (previous && !previous->empty()) {
    std::vector<RigCamera> prev = *previous;
    std::map<std::string, int> prev_of_serial;
    for (size_t i = 0; i < prev.size(); ++i) prev_of_serial[prev[i].serial] = static_cast<int>(i);
    std::map<std::pair<int64_t, int>, Track> track_of;  // (point, placement) -> views
    for (const auto& im : sm.images) {
      auto shot = shot_of.find(im.name);
      if (shot == shot_of.end()) continue;
      auto pi = prev_of_serial.find(shot->second.design->serial);
      if (pi == prev_of_serial.end()) continue;
      RigCamera& pc = prev[pi->second];
      if (pc.width != im.camera.width && pc.width > 0) pc = pc.Scaled(static_cast<double>(im.camera.width) / pc.width);
      for (size_t k = 0; k < im.points2d.size(); ++k) {
        if (im.point3d_ids[k] < 0) continue;
        track_of[{im.point3d_ids[k], shot->second.placement}].push_back({pi->second, im.points2d[k]});
      }
    }
    std::vector<Track> tracks;
    for (auto& [key, t] : track_of) tracks.push_back(std::move(t));
    CameraCheckOptions co;
    co.moved_mm = o.moved_mm;
    co.moved_deg = o.moved_deg;
    FR_ASSIGN_OR_RETURN(std::vector<CameraCheck> checks, CheckCameras(prev, tracks, co));
    for (auto& fit : out.cameras) {
      auto pi = prev_of_serial.find(fit.camera.serial);
      if (pi == prev_of_serial.end()) continue;
      const CameraCheck& c = checks[pi->second];
      fit.moved_points = c.points;
      if (c.points == 0 || c.moved_mm < 0) continue;
      fit.moved_mm = c.moved_mm;
      fit.moved_deg = c.moved_deg;
      fit.moved_sd_mm = c.moved_sd_mm;
      fit.moved_sd_deg = c.moved_sd_deg;
      fit.moved_residual_px = c.residual_px;
      fit.moved_motion_px = c.image_motion_px;
      fit.moved_threshold_px = c.threshold_px;
      fit.moved = c.moved;
      if (fit.moved) out.moved.push_back(fit.camera.name);
    }
  }
  out.seconds = total.s();

  // Outputs (params.json last: its presence marks a finished calibration).
  const std::vector<RigCamera> cams = out.Cameras();
  FR_RETURN_IF_ERROR(WriteColmapModel(ws / "colmap", cams));
  FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "calibration.json", out.ToJson().dump(1) + "\n"));
  if (out.median_reproj_px > o.max_median_reproj_px) {
    return MakeError(
        ErrorCode::kFailedPrecondition,
        fmt::format("calibrate: median reprojection error {:.2f} px is above --max-reproj-px {:.2f} (report {})",
                    out.median_reproj_px, o.max_median_reproj_px, (ws / "calibration.json").string()));
  }
  std::vector<std::string> off_lens;
  for (const auto& c : out.cameras) {
    if (std::abs(c.focal_vs_design) > o.max_focal_deviation) {
      off_lens.push_back(fmt::format("{} {:+.1f} %", c.camera.name, 100 * c.focal_vs_design));
    }
  }
  if (!off_lens.empty()) {
    return MakeError(
        ErrorCode::kFailedPrecondition,
        fmt::format("calibrate: {} bodies' focal lengths are further than --max-focal-deviation {:.0f} % "
                    "from their lenses' ({}{}): the target photos do not fix focal length against "
                    "distance; not used (report {})",
                    off_lens.size(), 100 * o.max_focal_deviation,
                    fmt::join(off_lens.begin(), off_lens.begin() + std::min<size_t>(6, off_lens.size()), ", "),
                    off_lens.size() > 6 ? ", ..." : "", (ws / "calibration.json").string()));
  }
  FR_RETURN_IF_ERROR(WriteParamsJson(session::Layout::CamerasFile(ws), cams));
  return out;
}

}  // namespace facerig::recon
