#include "recon/calib/intrinsics.h"

#include <fmt/format.h>

#include <algorithm>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "common/base/log.h"
#include "common/base/parallel.h"
#include "common/base/stats.h"
#include "common/base/time.h"
#include "common/camera/rig_design.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"

namespace facerig::recon {

namespace fs = std::filesystem;
using json = nlohmann::json;

Status IntrinsicsOptions::Check() const {
  if (min_views < 3) return MakeError(ErrorCode::kInvalidArgument, "calibrate-intrinsics: --min-views must be >= 3");
  if (!(max_view_rms_px > 0) || !(max_rms_px > 0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "calibrate-intrinsics: --max-rms-px and --max-view-rms-px must be > 0");
  }
  if (!(max_focal_deviation > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "calibrate-intrinsics: --max-focal-deviation must be > 0");
  }
  if (threads < 0) return MakeError(ErrorCode::kInvalidArgument, "calibrate-intrinsics: --threads must be >= 0");
  return OkStatus();
}

std::map<std::string, RigCamera> IntrinsicsCalibration::BySerial() const {
  std::map<std::string, RigCamera> out;
  for (const auto& b : bodies) out[b.camera.serial] = b.camera;
  return out;
}

json IntrinsicsCalibration::ToJson() const {
  json a = json::array();
  for (const auto& b : bodies) {
    const RigCamera& c = b.camera;
    a.push_back({{"position", c.name},
                 {"serial", c.serial},
                 {"model", c.model},
                 {"width", c.width},
                 {"height", c.height},
                 {"fx", c.fx},
                 {"fy", c.fy},
                 {"cx", c.cx},
                 {"cy", c.cy},
                 {"distortion", {c.k1, c.k2, c.p1, c.p2}},
                 {"photos", b.photos},
                 {"views", b.views},
                 {"rms_px", b.rms_px},
                 {"fx_sd_px", b.fx_sd_px},
                 {"cx_sd_px", b.cx_sd_px},
                 {"cy_sd_px", b.cy_sd_px},
                 {"focal_vs_design", b.focal_vs_design},
                 {"dropped_shots", b.dropped}});
  }
  return {{"bodies", a},
          {"calibrated", bodies.size()},
          {"failed", failed},
          {"median_rms_px", median_rms_px},
          {"pixel_convention", "corner (the centre of pixel (0, 0) is (0.5, 0.5))"},
          {"seconds", seconds}};
}

bool FindBoardCorners(const std::vector<uint8_t>& grey, int width, int height, const IntrinsicsBoard& board,
                      std::vector<Eigen::Vector2d>* corners) {
  cv::Mat img(height, width, CV_8UC1, const_cast<uint8_t*>(grey.data()));
  const cv::Size pattern(board.columns, board.rows);
  // Found on a copy of at most kSearchPx on its long side (the search's cost grows with the area; a
  // full-size photo is 8688 px wide), then refined on the photo itself.
  constexpr int kSearchPx = 1100;
  const int k = std::max(1, (std::max(width, height) + kSearchPx - 1) / kSearchPx);
  cv::Mat small = img;
  if (k > 1) cv::resize(img, small, cv::Size(width / k, height / k), 0, 0, cv::INTER_AREA);
  std::vector<cv::Point2f> pts;
  bool found = cv::findChessboardCornersSB(small, pattern, pts, cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY);
  bool refine = k > 1;
  if (!found) {
    found = cv::findChessboardCorners(small, pattern, pts, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
    refine = found;
  }
  if (!found || pts.size() != static_cast<size_t>(board.columns * board.rows)) return false;
  if (refine) {
    // To the photo's pixels (centre convention: x_full = (x_small + 0.5) sx - 0.5, sx = width / the
    // copy's width), then sub-pixel on it in a window under half the smallest square.
    const float sx = static_cast<float>(width) / small.cols, sy = static_cast<float>(height) / small.rows;
    for (auto& p : pts) p = cv::Point2f((p.x + 0.5f) * sx - 0.5f, (p.y + 0.5f) * sy - 0.5f);
    double sq = 1e9;
    for (int r = 0; r < board.rows; ++r)
      for (int c = 0; c + 1 < board.columns; ++c) {
        sq = std::min<double>(sq, cv::norm(pts[r * board.columns + c] - pts[r * board.columns + c + 1]));
      }
    const int win = std::clamp(static_cast<int>(sq * 0.4), 2, 25);
    cv::cornerSubPix(img, pts, cv::Size(win, win), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 0.001));
  }
  corners->clear();
  for (const auto& p : pts) corners->emplace_back(p.x + 0.5, p.y + 0.5);  // OpenCV centre -> corner convention
  return true;
}

namespace {

struct View {
  int shot;
  std::vector<cv::Point2f> px;  // OpenCV convention
};

// One body's fit; `views` may shrink (dropped views).
Result<BodyIntrinsics> FitBody(const RigCamera& design, int width, int height, const IntrinsicsBoard& board,
                               std::vector<View> views, int photos, const IntrinsicsOptions& o) {
  BodyIntrinsics out;
  out.photos = photos;
  std::vector<cv::Point3f> grid;
  for (int r = 0; r < board.rows; ++r)
    for (int c = 0; c < board.columns; ++c) {
      grid.emplace_back(static_cast<float>(c * board.square_mm), static_cast<float>(r * board.square_mm), 0.f);
    }
  const double f0 = design.fx * width / design.width;
  cv::Mat K, dist, sd_intr, sd_extr, per_view;
  double rms = 0;
  for (int pass = 0; pass < 2; ++pass) {
    if (static_cast<int>(views.size()) < o.min_views) {
      return MakeError(
          ErrorCode::kFailedPrecondition,
          fmt::format("{} usable board views of {} photos, --min-views is {}", views.size(), photos, o.min_views));
    }
    std::vector<std::vector<cv::Point3f>> obj(views.size(), grid);
    std::vector<std::vector<cv::Point2f>> img;
    for (const auto& v : views) img.push_back(v.px);
    K = (cv::Mat_<double>(3, 3) << f0, 0, 0.5 * width - 0.5, 0, f0, 0.5 * height - 0.5, 0, 0, 1);
    dist = cv::Mat::zeros(1, 5, CV_64F);
    int flags = cv::CALIB_USE_INTRINSIC_GUESS | cv::CALIB_FIX_K3;
    if (o.fix_aspect) flags |= cv::CALIB_FIX_ASPECT_RATIO;
    if (o.model == IntrinsicsOptions::Model::kFocalK1) {
      flags |= cv::CALIB_FIX_PRINCIPAL_POINT | cv::CALIB_ZERO_TANGENT_DIST | cv::CALIB_FIX_K2;
    }
    std::vector<cv::Mat> rv, tv;
    rms = cv::calibrateCamera(obj, img, cv::Size(width, height), K, dist, rv, tv, sd_intr, sd_extr, per_view, flags,
                              cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 200, 1e-12));
    if (pass == 1) break;
    std::vector<View> kept;
    for (size_t v = 0; v < views.size(); ++v) {
      if (per_view.at<double>(static_cast<int>(v)) <= o.max_view_rms_px) {
        kept.push_back(views[v]);
      } else {
        out.dropped.push_back(views[v].shot);
      }
    }
    if (kept.size() == views.size()) break;
    views = std::move(kept);
  }
  RigCamera& c = out.camera;
  c = design;
  c.R.setIdentity();
  c.t.setZero();
  c.width = width;
  c.height = height;
  c.fx = K.at<double>(0, 0);
  c.fy = K.at<double>(1, 1);
  c.cx = K.at<double>(0, 2) + 0.5;
  c.cy = K.at<double>(1, 2) + 0.5;
  c.k1 = dist.at<double>(0);
  c.k2 = dist.at<double>(1);
  c.p1 = dist.at<double>(2);
  c.p2 = dist.at<double>(3);
  c.k3 = 0;
  out.views = static_cast<int>(views.size());
  out.rms_px = rms;
  // OpenCV's order: fx, fy, cx, cy, k1, ...; with the aspect fixed, fx's deviation is reported as fy's.
  out.fx_sd_px = sd_intr.rows >= 2 ? std::max(sd_intr.at<double>(0), sd_intr.at<double>(1)) : 0;
  out.cx_sd_px = sd_intr.rows >= 4 ? sd_intr.at<double>(2) : 0;
  out.cy_sd_px = sd_intr.rows >= 4 ? sd_intr.at<double>(3) : 0;
  out.focal_vs_design = c.fx / f0 - 1;
  if (rms > o.max_rms_px) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("RMS reprojection {:.3f} px over --max-rms-px {:.3f}", rms, o.max_rms_px));
  }
  if (std::abs(out.focal_vs_design) > o.max_focal_deviation) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("focal length {:+.2f} % from the lens's, over --max-focal-deviation {:.0f} %",
                                 100 * out.focal_vs_design, 100 * o.max_focal_deviation));
  }
  return out;
}

}  // namespace

Result<IntrinsicsCalibration> CalibrateIntrinsics(const RigSpec& rig, const std::vector<BoardPhoto>& photos,
                                                  const IntrinsicsOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  if (rig.intrinsics_board.columns <= 0) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     "calibrate-intrinsics: the rig file has no \"intrinsics_board\" (columns, rows, square_mm)");
  }
  Stopwatch total;
  struct Body {
    const CameraSpec* spec = nullptr;
    std::optional<RigCamera> design;
    std::vector<const BoardPhoto*> photos;
  };
  std::map<std::string, Body> bodies;  // by serial
  for (const auto& p : photos) {
    const CameraSpec* s = rig.Find(p.serial);
    if (!s) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("calibrate-intrinsics: photo {} is of body {} which the rig file does not list",
                                   p.file.string(), p.serial));
    }
    Body& b = bodies[p.serial];
    b.spec = s;
    b.photos.push_back(&p);
  }
  std::vector<Body*> order;
  for (auto& [serial, b] : bodies) {
    b.design = DesignCamera(rig, *b.spec);
    order.push_back(&b);
  }
  std::sort(order.begin(), order.end(), [](const Body* a, const Body* b) { return a->spec->index < b->spec->index; });

  std::vector<Result<BodyIntrinsics>> results(order.size(), MakeError(ErrorCode::kInternal, "not run"));
  ParallelFor(
      static_cast<int>(order.size()),
      [&](int i) {
        const Body& b = *order[i];
        if (!b.design) {
          results[i] =
              MakeError(ErrorCode::kFailedPrecondition,
                        fmt::format("its model '{}' has no lens_mm / sensor_width_mm in the rig file", b.spec->model));
          return;
        }
        std::vector<View> views;
        int w = 0, h = 0;
        Status bad;
        for (const BoardPhoto* p : b.photos) {
          auto bytes = ReadFile(p->file);
          if (!bytes.ok()) {
            bad = bytes.error().WithContext(fmt::format("shot {}", p->shot));
            break;
          }
          int pw = 0, ph = 0;
          auto rgb = DecodeJpegRgb(*bytes, &pw, &ph);
          if (!rgb.ok()) {
            bad = rgb.error().WithContext(fmt::format("shot {} ({})", p->shot, p->file.string()));
            break;
          }
          if (w == 0) w = pw, h = ph;
          if (pw != w || ph != h) {
            bad = MakeError(ErrorCode::kInvalidArgument,
                            fmt::format("shot {} is {}x{}, the others {}x{}", p->shot, pw, ph, w, h));
            break;
          }
          std::vector<uint8_t> grey(static_cast<size_t>(w) * h);
          for (size_t k = 0; k < grey.size(); ++k) {
            grey[k] =
                static_cast<uint8_t>((77 * (*rgb)[3 * k] + 150 * (*rgb)[3 * k + 1] + 29 * (*rgb)[3 * k + 2]) >> 8);
          }
          std::vector<Eigen::Vector2d> corners;
          if (!FindBoardCorners(grey, w, h, rig.intrinsics_board, &corners)) continue;  // not this body's shot
          View v{p->shot, {}};
          for (const auto& c : corners)
            v.px.emplace_back(static_cast<float>(c.x() - 0.5), static_cast<float>(c.y() - 0.5));
          views.push_back(std::move(v));
        }
        if (!bad.ok()) {
          results[i] = bad.error();
          return;
        }
        std::sort(views.begin(), views.end(), [](const View& x, const View& y) { return x.shot < y.shot; });
        results[i] =
            FitBody(*b.design, w, h, rig.intrinsics_board, std::move(views), static_cast<int>(b.photos.size()), o);
      },
      o.threads);
  IntrinsicsCalibration out;
  out.model = o.model == IntrinsicsOptions::Model::kFull ? "full" : "focal-k1";
  std::vector<double> rms;
  for (size_t i = 0; i < order.size(); ++i) {
    const std::string& pos = order[i]->spec->position;
    if (!results[i].ok()) {
      out.failed[pos] = results[i].error().message;
      Logger("recon.calib")->warn("calibrate-intrinsics: {}: {}", pos, results[i].error().message);
      continue;
    }
    results[i]->camera.index = order[i]->spec->index;
    rms.push_back(results[i]->rms_px);
    out.bodies.push_back(std::move(*results[i]));
  }
  out.median_rms_px = rms.empty() ? 0 : UpperMedian(rms);
  out.seconds = total.s();
  if (out.bodies.empty()) {
    std::string why;
    for (const auto& [pos, w] : out.failed) why += fmt::format("{}{}: {}", why.empty() ? "" : "; ", pos, w);
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate-intrinsics: no body calibrated ({}); photograph the board with "
                                 "rigctl calibrate-intrinsics",
                                 why.size() > 600 ? why.substr(0, 600) + " ..." : why));
  }
  return out;
}

}  // namespace facerig::recon
