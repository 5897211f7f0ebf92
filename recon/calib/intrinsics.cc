#include "recon/calib/intrinsics.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>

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
  json shape = {{"shape", board.fitted ? "bent" : "flat"}};
  if (board.fitted) {
    json mono = json::array();
    for (const auto& [ea, eb] : BoardSurface::Monomials()) mono.push_back({ea, eb});
    shape["coefficients_mm"] = board.coefficients;
    shape["monomials_uv"] = mono;
    shape["peak_to_valley_mm"] = board.peak_to_valley_mm;
    shape["bodies"] = board.bodies;
    shape["views"] = board.views;
  }
  return {{"bodies", a},
          {"board", shape},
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
  // Orientation: a board of columns x rows inner corners (one even, one odd) looks the same turned by
  // 180 deg but for its colours: the square outside corner 0 is black as printed (OpenCV's pattern
  // generator's top-left), the one outside the last corner white. The detector may list the corners
  // from either end; a shared board surface (step 5) needs them in the print's order.
  const int n = board.columns * board.rows;
  // A listing that runs along the rows the other way is the board's mirror image (as if seen from
  // behind): seen from the front, rows run right and columns down, (x1 - x0) x (x_cols - x0) > 0.
  const cv::Point2f along = pts[1] - pts[0], down = pts[board.columns] - pts[0];
  if (along.x * down.y - along.y * down.x < 0) {
    for (int r = 0; r < board.rows; ++r) {
      std::reverse(pts.begin() + r * board.columns, pts.begin() + (r + 1) * board.columns);
    }
  }
  auto mean_at = [&](cv::Point2f c) {
    const int r = std::max(1, static_cast<int>(0.15 * cv::norm(pts[1] - pts[0])));
    const cv::Rect box(static_cast<int>(c.x) - r, static_cast<int>(c.y) - r, 2 * r + 1, 2 * r + 1);
    const cv::Rect in = box & cv::Rect(0, 0, img.cols, img.rows);
    return in.area() > 0 ? cv::mean(img(in))[0] : 128.0;
  };
  const cv::Point2f first = pts[0] - 0.5f * (pts[1] - pts[0]) - 0.5f * (pts[board.columns] - pts[0]);
  const cv::Point2f last =
      pts[n - 1] + 0.5f * (pts[n - 1] - pts[n - 2]) + 0.5f * (pts[n - 1] - pts[n - 1 - board.columns]);
  if (mean_at(first) > mean_at(last)) std::reverse(pts.begin(), pts.end());
  corners->clear();
  for (const auto& p : pts) corners->emplace_back(p.x + 0.5, p.y + 0.5);  // OpenCV centre -> corner convention
  return true;
}

namespace {

struct View {
  int shot;
  std::vector<cv::Point2f> px;  // OpenCV convention
};

// One body's fit: the kept views, its intrinsics (OpenCV's pixel convention) and the views' poses.
struct BodyFit {
  const CameraSpec* spec = nullptr;
  RigCamera design;
  int width = 0, height = 0;
  std::vector<View> views;
  std::array<double, 8> intr{};             // fx fy cx cy k1 k2 p1 p2
  std::vector<std::array<double, 6>> pose;  // per kept view: angle-axis, translation (mm), camera from board
  BodyIntrinsics out;
};

std::vector<cv::Point3f> Grid(const IntrinsicsBoard& board) {
  std::vector<cv::Point3f> grid;
  for (int r = 0; r < board.rows; ++r)
    for (int c = 0; c < board.columns; ++c) {
      grid.emplace_back(static_cast<float>(c * board.square_mm), static_cast<float>(r * board.square_mm), 0.f);
    }
  return grid;
}

// Steps 2-3 (the flat board), into `fit`; `fit->views` shrinks by the dropped views.
Status FitBody(const IntrinsicsBoard& board, int photos, const IntrinsicsOptions& o, BodyFit* fit) {
  BodyIntrinsics& out = fit->out;
  out.photos = photos;
  const std::vector<cv::Point3f> grid = Grid(board);
  const int width = fit->width, height = fit->height;
  const double f0 = fit->design.fx * width / fit->design.width;
  cv::Mat K, dist, sd_intr, sd_extr, per_view;
  std::vector<cv::Mat> rv, tv;
  double rms = 0;
  std::vector<View>& views = fit->views;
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
    rv.clear();
    tv.clear();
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
  fit->intr = {K.at<double>(0, 0), K.at<double>(1, 1), K.at<double>(0, 2), K.at<double>(1, 2),
               dist.at<double>(0), dist.at<double>(1), dist.at<double>(2), dist.at<double>(3)};
  fit->pose.clear();
  for (size_t v = 0; v < views.size(); ++v) {
    fit->pose.push_back({rv[v].at<double>(0), rv[v].at<double>(1), rv[v].at<double>(2), tv[v].at<double>(0),
                         tv[v].at<double>(1), tv[v].at<double>(2)});
  }
  out.views = static_cast<int>(views.size());
  out.rms_px = rms;
  // OpenCV's order: fx, fy, cx, cy, k1, ...; with the aspect fixed, fx's deviation is reported as fy's.
  out.fx_sd_px = sd_intr.rows >= 2 ? std::max(sd_intr.at<double>(0), sd_intr.at<double>(1)) : 0;
  out.cx_sd_px = sd_intr.rows >= 4 ? sd_intr.at<double>(2) : 0;
  out.cy_sd_px = sd_intr.rows >= 4 ? sd_intr.at<double>(3) : 0;
  return OkStatus();
}

// The fit's intrinsics into the body's camera (RigCamera's corner convention), and step 4's checks.
Status Finish(const IntrinsicsOptions& o, double rms_factor, BodyFit* fit) {
  RigCamera& c = fit->out.camera;
  c = fit->design;
  c.R.setIdentity();
  c.t.setZero();
  c.width = fit->width;
  c.height = fit->height;
  c.fx = fit->intr[0];
  c.fy = o.fix_aspect ? fit->intr[0] : fit->intr[1];
  c.cx = fit->intr[2] + 0.5;
  c.cy = fit->intr[3] + 0.5;
  c.k1 = fit->intr[4];
  c.k2 = fit->intr[5];
  c.p1 = fit->intr[6];
  c.p2 = fit->intr[7];
  c.k3 = 0;
  const double f0 = fit->design.fx * fit->width / fit->design.width;
  fit->out.focal_vs_design = c.fx / f0 - 1;
  if (fit->out.rms_px > rms_factor * o.max_rms_px) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("RMS reprojection {:.3f} px over --max-rms-px {:.3f}", fit->out.rms_px, o.max_rms_px));
  }
  if (std::abs(fit->out.focal_vs_design) > o.max_focal_deviation) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("focal length {:+.2f} % from the lens's, over --max-focal-deviation {:.0f} %",
                                 100 * fit->out.focal_vs_design, 100 * o.max_focal_deviation));
  }
  return OkStatus();
}

// u, v of corner (c, r): its offset from the grid's centre over the grid's half extent.
Eigen::Vector2d CornerUv(const IntrinsicsBoard& board, int c, int r) {
  const double hc = 0.5 * (board.columns - 1), hr = 0.5 * (board.rows - 1);
  return {(c - hc) / hc, (r - hr) / hr};
}

constexpr int kShapeTerms = 12;

// One corner's reprojection through a body's intrinsics (OpenCV's pixel convention and distortion),
// its view's pose and the board's surface; 2 residuals in px.
struct CornerCost {
  double x, y, X, Y;
  std::array<double, kShapeTerms> basis;  // the monomials at the corner's u, v
  bool same_aspect;
  template <typename T>
  bool operator()(const T* in, const T* pose, const T* shape, T* r) const {
    T z(0);
    for (int k = 0; k < kShapeTerms; ++k) z += shape[k] * basis[k];
    const T P[3] = {T(X), T(Y), z};
    T Q[3];
    ceres::AngleAxisRotatePoint(pose, P, Q);
    Q[0] += pose[3];
    Q[1] += pose[4];
    Q[2] += pose[5];
    const T xn = Q[0] / Q[2], yn = Q[1] / Q[2];
    const T r2 = xn * xn + yn * yn;
    const T radial = T(1) + in[4] * r2 + in[5] * r2 * r2;
    const T xd = xn * radial + T(2) * in[6] * xn * yn + in[7] * (r2 + T(2) * xn * xn);
    const T yd = yn * radial + in[6] * (r2 + T(2) * yn * yn) + T(2) * in[7] * xn * yn;
    const T fy = same_aspect ? in[0] : in[1];
    r[0] = in[0] * xd + in[2] - T(x);
    r[1] = fy * yd + in[3] - T(y);
    return true;
  }
};

// Step 5 over `fits`: the shared board surface, the intrinsics and poses refined with it; each body's
// RMS and standard deviations replaced by the joint fit's.
void FitBoardSurface(const IntrinsicsBoard& board, const IntrinsicsOptions& o, const std::vector<BodyFit*>& fits,
                     BoardSurface* surface) {
  const auto& mono = BoardSurface::Monomials();
  surface->coefficients.assign(kShapeTerms, 0.0);
  ceres::Problem problem;
  std::vector<int> held;
  if (o.fix_aspect) held.push_back(1);
  if (o.model == IntrinsicsOptions::Model::kFocalK1) {
    for (int k : {2, 3, 5, 6, 7}) held.push_back(k);
  }
  struct Block {
    ceres::ResidualBlockId id;
    size_t body;
  };
  std::vector<Block> blocks;
  int views = 0;
  for (size_t b = 0; b < fits.size(); ++b) {
    BodyFit& f = *fits[b];
    for (size_t v = 0; v < f.views.size(); ++v, ++views) {
      for (int r = 0; r < board.rows; ++r)
        for (int c = 0; c < board.columns; ++c) {
          const cv::Point2f& px = f.views[v].px[r * board.columns + c];
          const Eigen::Vector2d uv = CornerUv(board, c, r);
          CornerCost cost{px.x, px.y, c * board.square_mm, r * board.square_mm, {}, o.fix_aspect};
          for (int k = 0; k < kShapeTerms; ++k) {
            cost.basis[k] = std::pow(uv.x(), mono[k].first) * std::pow(uv.y(), mono[k].second);
          }
          auto* fn = new ceres::AutoDiffCostFunction<CornerCost, 2, 8, 6, kShapeTerms>(new CornerCost(cost));
          blocks.push_back(
              {problem.AddResidualBlock(fn, nullptr, f.intr.data(), f.pose[v].data(), surface->coefficients.data()),
               b});
        }
    }
    if (!held.empty()) problem.SetManifold(f.intr.data(), new ceres::SubsetManifold(8, held));
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  auto* order = new ceres::ParameterBlockOrdering;
  for (BodyFit* f : fits) {
    for (auto& p : f->pose) order->AddElementToGroup(p.data(), 0);
    order->AddElementToGroup(f->intr.data(), 1);
  }
  order->AddElementToGroup(surface->coefficients.data(), 1);
  so.linear_solver_ordering.reset(order);
  so.num_threads = o.threads > 0 ? o.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  so.max_num_iterations = 100;
  so.function_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  surface->fitted = summary.IsSolutionUsable();
  surface->bodies = static_cast<int>(fits.size());
  surface->views = views;

  // Per body: RMS over its corners, and its residual variance for the covariance's scale.
  std::vector<double> ssr(fits.size(), 0.0);
  std::vector<int> n(fits.size(), 0);
  for (const Block& bl : blocks) {
    double cost = 0;
    problem.EvaluateResidualBlock(bl.id, false, &cost, nullptr, nullptr);
    ssr[bl.body] += 2 * cost;
    ++n[bl.body];
  }
  const int free_intr = 8 - static_cast<int>(held.size());
  ceres::Covariance::Options co;
  co.num_threads = so.num_threads;
  ceres::Covariance cov(co);
  std::vector<std::pair<const double*, const double*>> want;
  for (BodyFit* f : fits) want.emplace_back(f->intr.data(), f->intr.data());
  const bool have_cov = cov.Compute(want, &problem);
  if (!have_cov) {
    Logger("recon.calib")
        ->warn(
            "calibrate-intrinsics: no covariance of the joint fit; standard deviations are the "
            "flat-board fits'");
  }
  for (size_t b = 0; b < fits.size(); ++b) {
    BodyFit& f = *fits[b];
    f.out.rms_px = n[b] ? std::sqrt(ssr[b] / n[b]) : 0;
    if (!have_cov) continue;
    const int dof = 2 * n[b] - 6 * static_cast<int>(f.views.size()) - free_intr;
    const double s2 = dof > 0 ? ssr[b] / dof : 0;
    double C[64];
    if (!cov.GetCovarianceBlock(f.intr.data(), f.intr.data(), C)) continue;
    f.out.fx_sd_px = std::sqrt(std::max(0.0, C[0] * s2));
    f.out.cx_sd_px = std::sqrt(std::max(0.0, C[2 * 8 + 2] * s2));
    f.out.cy_sd_px = std::sqrt(std::max(0.0, C[3 * 8 + 3] * s2));
  }

  // Peak to valley over the inner corners after the best plane.
  Eigen::MatrixXd A(board.columns * board.rows, 3);
  Eigen::VectorXd z(A.rows());
  for (int r = 0; r < board.rows; ++r)
    for (int c = 0; c < board.columns; ++c) {
      const Eigen::Vector2d uv = CornerUv(board, c, r);
      A.row(r * board.columns + c) << 1, uv.x(), uv.y();
      z(r * board.columns + c) = surface->Z(uv.x(), uv.y());
    }
  const Eigen::VectorXd res = z - A * A.colPivHouseholderQr().solve(z);
  surface->peak_to_valley_mm = res.maxCoeff() - res.minCoeff();
  Logger("recon.calib")
      ->info(
          "calibrate-intrinsics: the board's surface from {} views of {} bodies: {:.3f} mm peak to valley over "
          "its corners ({} iterations, {})",
          views, fits.size(), surface->peak_to_valley_mm, summary.iterations.size(),
          summary.IsSolutionUsable() ? "converged" : summary.message);
}

// What both entry points refuse before any work: bad options, a rig file without the board.
Status CheckInputs(const RigSpec& rig, const IntrinsicsOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  if (rig.intrinsics_board.columns <= 0) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     "calibrate-intrinsics: the rig file has no \"intrinsics_board\" (columns, rows, square_mm)");
  }
  return OkStatus();
}

}  // namespace

const std::vector<std::pair<int, int>>& BoardSurface::Monomials() {
  static const std::vector<std::pair<int, int>> m{{2, 0}, {1, 1}, {0, 2}, {3, 0}, {2, 1}, {1, 2},
                                                  {0, 3}, {4, 0}, {3, 1}, {2, 2}, {1, 3}, {0, 4}};
  return m;
}

double BoardSurface::Z(double u, double v) const {
  double z = 0;
  const auto& m = Monomials();
  for (size_t k = 0; k < coefficients.size() && k < m.size(); ++k) {
    z += coefficients[k] * std::pow(u, m[k].first) * std::pow(v, m[k].second);
  }
  return z;
}

Result<IntrinsicsCalibration> CalibrateIntrinsicsFromCorners(const RigSpec& rig, std::vector<BodyBoardViews> bodies,
                                                             const IntrinsicsOptions& o) {
  FR_RETURN_IF_ERROR(CheckInputs(rig, o));
  const IntrinsicsBoard& board = rig.intrinsics_board;
  Stopwatch total;
  const size_t n_corners = static_cast<size_t>(board.columns) * board.rows;
  std::vector<BodyFit> fits(bodies.size());
  std::vector<std::string> why(bodies.size());
  for (size_t i = 0; i < bodies.size(); ++i) {
    const CameraSpec* s = rig.Find(bodies[i].serial);
    if (!s) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("calibrate-intrinsics: body {} is not in the rig file", bodies[i].serial));
    }
    fits[i].spec = s;
    auto d = DesignCamera(rig, *s);
    if (!d) {
      why[i] = fmt::format("its model '{}' has no lens_mm / sensor_width_mm in the rig file", s->model);
      continue;
    }
    fits[i].design = *d;
    fits[i].width = bodies[i].width;
    fits[i].height = bodies[i].height;
    for (auto& v : bodies[i].views) {
      if (v.corners.size() != n_corners) {
        return MakeError(ErrorCode::kInvalidArgument,
                         fmt::format("calibrate-intrinsics: body {} shot {}: {} corners, the board has {}",
                                     bodies[i].serial, v.shot, v.corners.size(), n_corners));
      }
      View w{v.shot, {}};
      for (const auto& c : v.corners)
        w.px.emplace_back(static_cast<float>(c.x() - 0.5), static_cast<float>(c.y() - 0.5));
      fits[i].views.push_back(std::move(w));
    }
    std::sort(fits[i].views.begin(), fits[i].views.end(), [](const View& x, const View& y) { return x.shot < y.shot; });
  }
  std::vector<int> order(fits.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return fits[a].spec->index < fits[b].spec->index; });

  // Steps 2-4 per body (flat); with the surface to come, a body's RMS is judged after it, and only a
  // body far off (3 x --max-rms-px) is left out of it.
  const bool bent = o.board_shape == IntrinsicsOptions::BoardShape::kBent;
  ParallelFor(
      static_cast<int>(fits.size()),
      [&](int i) {
        if (!why[i].empty()) return;
        Status st = FitBody(board, bodies[i].photos, o, &fits[i]);
        if (st.ok()) st = Finish(o, bent ? 3.0 : 1.0, &fits[i]);
        if (!st.ok()) why[i] = st.error().message;
      },
      o.threads);
  IntrinsicsCalibration out;
  out.model = o.model == IntrinsicsOptions::Model::kFull ? "full" : "focal-k1";
  std::vector<BodyFit*> joint;
  for (int i : order)
    if (why[i].empty()) joint.push_back(&fits[i]);
  if (bent && !joint.empty()) {
    FitBoardSurface(board, o, joint, &out.board);
    for (int i : order) {
      if (!why[i].empty()) continue;
      Status st = Finish(o, 1.0, &fits[i]);
      if (!st.ok()) why[i] = st.error().message;
    }
  }
  std::vector<double> rms;
  for (int i : order) {
    const std::string& pos = fits[i].spec->position;
    if (!why[i].empty()) {
      out.failed[pos] = why[i];
      Logger("recon.calib")->warn("calibrate-intrinsics: {}: {}", pos, why[i]);
      continue;
    }
    fits[i].out.camera.index = fits[i].spec->index;
    rms.push_back(fits[i].out.rms_px);
    out.bodies.push_back(std::move(fits[i].out));
  }
  out.median_rms_px = rms.empty() ? 0 : UpperMedian(rms);
  out.seconds = total.s();
  if (out.bodies.empty()) {
    std::string all;
    for (const auto& [pos, w] : out.failed) all += fmt::format("{}{}: {}", all.empty() ? "" : "; ", pos, w);
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate-intrinsics: no body calibrated ({}); photograph the board with "
                                 "rigctl calibrate-intrinsics",
                                 all.size() > 600 ? all.substr(0, 600) + " ..." : all));
  }
  return out;
}

Result<IntrinsicsCalibration> CalibrateIntrinsics(const RigSpec& rig, const std::vector<BoardPhoto>& photos,
                                                  const IntrinsicsOptions& o) {
  FR_RETURN_IF_ERROR(CheckInputs(rig, o));
  Stopwatch total;
  std::map<std::string, std::vector<const BoardPhoto*>> by_serial;
  for (const auto& p : photos) {
    if (!rig.Find(p.serial)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("calibrate-intrinsics: photo {} is of body {} which the rig file does not list",
                                   p.file.string(), p.serial));
    }
    by_serial[p.serial].push_back(&p);
  }
  std::vector<BodyBoardViews> bodies;
  std::vector<const std::vector<const BoardPhoto*>*> their;
  for (const auto& [serial, ps] : by_serial) {
    bodies.push_back({serial, 0, 0, static_cast<int>(ps.size()), {}});
    their.push_back(&ps);
  }
  // Step 1 per body; a photo that cannot be read fails its body (named), not the run.
  std::vector<std::string> unreadable(bodies.size());
  ParallelFor(
      static_cast<int>(bodies.size()),
      [&](int i) {
        BodyBoardViews& b = bodies[i];
        for (const BoardPhoto* p : *their[i]) {
          auto bytes = ReadFile(p->file);
          if (!bytes.ok()) {
            unreadable[i] = bytes.error().WithContext(fmt::format("shot {}", p->shot)).message;
            return;
          }
          int pw = 0, ph = 0;
          auto rgb = DecodeJpegRgb(*bytes, &pw, &ph);
          if (!rgb.ok()) {
            unreadable[i] = rgb.error().WithContext(fmt::format("shot {} ({})", p->shot, p->file.string())).message;
            return;
          }
          if (b.width == 0) b.width = pw, b.height = ph;
          if (pw != b.width || ph != b.height) {
            unreadable[i] = fmt::format("shot {} is {}x{}, the others {}x{}", p->shot, pw, ph, b.width, b.height);
            return;
          }
          std::vector<uint8_t> grey(static_cast<size_t>(pw) * ph);
          for (size_t k = 0; k < grey.size(); ++k) {
            grey[k] =
                static_cast<uint8_t>((77 * (*rgb)[3 * k] + 150 * (*rgb)[3 * k + 1] + 29 * (*rgb)[3 * k + 2]) >> 8);
          }
          BoardView v;
          v.shot = p->shot;
          if (FindBoardCorners(grey, pw, ph, rig.intrinsics_board, &v.corners)) b.views.push_back(std::move(v));
        }
      },
      o.threads);
  std::map<std::string, std::string> failed;
  std::vector<BodyBoardViews> readable;
  for (size_t i = 0; i < bodies.size(); ++i) {
    if (unreadable[i].empty()) {
      readable.push_back(std::move(bodies[i]));
    } else {
      failed[rig.Find(bodies[i].serial)->position] = unreadable[i];
      Logger("recon.calib")->warn("calibrate-intrinsics: {}: {}", rig.Find(bodies[i].serial)->position, unreadable[i]);
    }
  }
  if (readable.empty()) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate-intrinsics: no body's board photos could be read (first: {})",
                                 failed.empty() ? "none given" : failed.begin()->second));
  }
  FR_ASSIGN_OR_RETURN(IntrinsicsCalibration out, CalibrateIntrinsicsFromCorners(rig, std::move(readable), o));
  for (auto& [pos, w] : failed) out.failed[pos] = w;
  out.seconds = total.s();
  return out;
}

}  // namespace facerig::recon
