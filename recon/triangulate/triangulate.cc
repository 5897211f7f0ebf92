#include "recon/triangulate/triangulate.h"

#include <Eigen/Dense>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace facerig::recon {

Status TriangulateOptions::Check() const {
  if (!(inlier_fraction > 0) || !(bad_view_factor > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "inlier_fraction and bad_view_factor must be > 0");
  }
  if (min_views < 2) return MakeError(ErrorCode::kInvalidArgument, "min_views must be >= 2");
  if (min_ray_angle_deg < 0 || min_ray_angle_deg >= 90) {
    return MakeError(ErrorCode::kInvalidArgument, "min_ray_angle_deg must be in [0, 90)");
  }
  if (refine_iterations < 0) return MakeError(ErrorCode::kInvalidArgument, "refine_iterations must be >= 0");
  if (!(prior_noise_fraction > 0) || !(prior_noise_dof >= 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "prior_noise_fraction must be > 0 and prior_noise_dof >= 0");
  }
  return OkStatus();
}

Eigen::Vector3d TriangulateLinear(const std::vector<const RigCamera*>& cameras, const std::vector<Eigen::Vector2d>& xy) {
  Eigen::MatrixXd A(2 * cameras.size(), 4);
  for (size_t i = 0; i < cameras.size(); ++i) {
    Eigen::Matrix<double, 3, 4> P;
    P << cameras[i]->R, cameras[i]->t;
    A.row(2 * i) = xy[i].x() * P.row(2) - P.row(0);
    A.row(2 * i + 1) = xy[i].y() * P.row(2) - P.row(1);
  }
  // Rows scaled to unit norm (cameras at different distances weigh alike).
  for (int r = 0; r < A.rows(); ++r) A.row(r) /= std::max(A.row(r).norm(), 1e-12);
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d X = svd.matrixV().col(3);
  if (std::abs(X(3)) < 1e-15) return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  return X.head<3>() / X(3);
}

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Obs {
  const RigCamera* cam;
  Eigen::Vector2d px;
  Eigen::Vector2d xy;      // undistorted normalized
  Eigen::Vector3d ray;     // world direction
  double tol;              // pixels
  double face_px;          // the face's size in the view, pixels (the detector's error scales with it)
  int view;
};

// Reprojection error in pixels (infinite behind the camera).
double Error(const Obs& o, const Eigen::Vector3d& X) {
  Eigen::Vector2d p;
  double depth = 0;
  if (!o.cam->Project(X, &p, &depth) || depth <= 0) return std::numeric_limits<double>::infinity();
  return (p - o.px).norm();
}

Eigen::Vector3d Linear(const std::vector<const Obs*>& obs) {
  std::vector<const RigCamera*> c;
  std::vector<Eigen::Vector2d> xy;
  for (const Obs* o : obs) {
    c.push_back(o->cam);
    xy.push_back(o->xy);
  }
  return TriangulateLinear(c, xy);
}

// The pixel residuals of X in the views `obs` (#2n) and, if J is given, their Jacobian (#2n by 3,
// pixels per mm; central differences, 1e-3 mm).
void Residuals(const std::vector<const Obs*>& obs, const Eigen::Vector3d& X, Eigen::VectorXd* r,
               Eigen::MatrixXd* J = nullptr) {
  auto at = [&](const Eigen::Vector3d& P, Eigen::VectorXd* out) {
    out->resize(2 * obs.size());
    for (size_t i = 0; i < obs.size(); ++i) {
      Eigen::Vector2d p;
      obs[i]->cam->Project(P, &p);
      out->segment<2>(2 * i) = p - obs[i]->px;
    }
  };
  at(X, r);
  if (!J) return;
  J->resize(r->size(), 3);
  Eigen::VectorXd rp, rm;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d(k) = 1e-3;
    at(X + d, &rp);
    at(X - d, &rm);
    J->col(k) = (rp - rm) / 2e-3;
  }
}

// Gauss-Newton on the pixel residuals.
Eigen::Vector3d Refine(const std::vector<const Obs*>& obs, Eigen::Vector3d X, int iterations) {
  for (int it = 0; it < iterations; ++it) {
    Eigen::VectorXd r0;
    Eigen::MatrixXd J;
    Residuals(obs, X, &r0, &J);
    const Eigen::Vector3d step = (J.transpose() * J).ldlt().solve(-J.transpose() * r0);
    if (!step.allFinite()) break;
    X += step;
    if (step.norm() < 1e-6) break;
  }
  return X;
}

struct PointFit {
  Eigen::Vector3d X = Eigen::Vector3d::Constant(kNaN);
  std::vector<const Obs*> inliers;
  double rms = kNaN;
  double sigma_mm = kNaN;
};

// Step 4 of the header: the per-axis standard deviation of the point fitted to `obs`.
double PointSigma(const std::vector<const Obs*>& obs, const Eigen::Vector3d& X, const TriangulateOptions& opt) {
  Eigen::VectorXd r;
  Eigen::MatrixXd J;
  Residuals(obs, X, &r, &J);
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  double rr = 0;
  for (size_t c = 0; c < obs.size(); ++c) {
    const double f2 = obs[c]->face_px * obs[c]->face_px;  // face_px is >= 1 (set so)
    info += J.middleRows<2>(2 * c).transpose() * J.middleRows<2>(2 * c) / f2;
    rr += r.segment<2>(2 * c).squaredNorm() / f2;
  }
  const double dof = 2.0 * obs.size() - 3 + opt.prior_noise_dof;
  if (!(dof > 0)) return kNaN;
  const double s2 = (rr + opt.prior_noise_dof * opt.prior_noise_fraction * opt.prior_noise_fraction) / dof;
  Eigen::LDLT<Eigen::Matrix3d> ldlt(info);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) return kNaN;
  const Eigen::Matrix3d cov = s2 * ldlt.solve(Eigen::Matrix3d::Identity());
  return std::sqrt(std::max(cov.trace(), 0.0) / 3);
}

std::vector<const Obs*> InliersOf(const std::vector<Obs>& obs, const Eigen::Vector3d& X, double* sum) {
  std::vector<const Obs*> in;
  *sum = 0;
  for (const Obs& o : obs) {
    const double e = Error(o, X);
    if (e <= o.tol) {
      in.push_back(&o);
      *sum += e / o.tol;
    }
  }
  return in;
}

PointFit FitPoint(const std::vector<Obs>& obs, const TriangulateOptions& opt) {
  PointFit best;
  double best_sum = std::numeric_limits<double>::infinity();
  const double cos_min = std::cos(opt.min_ray_angle_deg * M_PI / 180.0);
  for (size_t i = 0; i < obs.size(); ++i) {
    for (size_t j = i + 1; j < obs.size(); ++j) {
      if (obs[i].ray.dot(obs[j].ray) > cos_min) continue;
      const Eigen::Vector3d X = Linear({&obs[i], &obs[j]});
      if (!X.allFinite()) continue;
      double sum = 0;
      auto in = InliersOf(obs, X, &sum);
      if (in.size() > best.inliers.size() || (in.size() == best.inliers.size() && sum < best_sum)) {
        best.X = X;
        best.inliers = std::move(in);
        best_sum = sum;
      }
    }
  }
  if (static_cast<int>(best.inliers.size()) < opt.min_views) return PointFit{};
  for (int round = 0; round < 2; ++round) {
    Eigen::Vector3d X = Refine(best.inliers, Linear(best.inliers), opt.refine_iterations);
    double sum = 0;
    auto in = InliersOf(obs, X, &sum);
    if (static_cast<int>(in.size()) < opt.min_views) break;
    best.X = X;
    const bool same = in.size() == best.inliers.size();
    best.inliers = std::move(in);
    if (same) break;
  }
  double ss = 0;
  for (const Obs* o : best.inliers) ss += std::pow(Error(*o, best.X), 2);
  best.rms = std::sqrt(ss / best.inliers.size());
  best.sigma_mm = PointSigma(best.inliers, best.X, opt);
  return best;
}
}  // namespace

Result<TriangulatedLandmarks> TriangulateLandmarks(const std::vector<LandmarkView>& views,
                                                   const TriangulateOptions& options) {
  FR_RETURN_IF_ERROR(options.Check());
  if (views.size() < 2) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("triangulation needs >= 2 views with a face, got {}", views.size()));
  }
  std::vector<bool> use(views.size(), true);
  TriangulatedLandmarks out;
  for (int pass = 0; pass < 3; ++pass) {
    out.points = Eigen::MatrixXd::Constant(kNumFacePoints, 3, kNaN);
    out.inliers = Eigen::VectorXi::Zero(kNumFacePoints);
    out.rms_px = Eigen::VectorXd::Constant(kNumFacePoints, kNaN);
    out.sigma_mm = Eigen::VectorXd::Constant(kNumFacePoints, kNaN);
    for (int l = 0; l < kNumFacePoints; ++l) {
      std::vector<Obs> obs;
      for (size_t v = 0; v < views.size(); ++v) {
        if (!use[v]) continue;
        const RigCamera& c = views[v].camera;
        Obs o;
        o.cam = &c;
        o.px = views[v].points.row(l).transpose();
        if (!o.px.allFinite()) continue;
        o.xy = c.Undistort(Eigen::Vector2d((o.px.x() - c.cx) / c.fx, (o.px.y() - c.cy) / c.fy));
        o.ray = c.PixelRay(o.px);
        o.face_px = std::max(views[v].face_px, 1.0);
        o.tol = options.inlier_fraction * o.face_px;
        o.view = static_cast<int>(v);
        obs.push_back(o);
      }
      PointFit f = FitPoint(obs, options);
      if (!f.X.allFinite()) continue;
      out.points.row(l) = f.X.transpose();
      out.inliers(l) = static_cast<int>(f.inliers.size());
      out.rms_px(l) = f.rms;
      out.sigma_mm(l) = f.sigma_mm;
    }
    // Views that disagree with the consensus as a whole.
    bool dropped = false;
    int in_use = static_cast<int>(std::count(use.begin(), use.end(), true));
    for (size_t v = 0; v < views.size() && in_use > 2; ++v) {
      if (!use[v]) continue;
      std::vector<double> r;
      for (int l = 0; l < kNumFacePoints; ++l) {
        if (!out.points.row(l).allFinite()) continue;
        Obs o;
        o.cam = &views[v].camera;
        o.px = views[v].points.row(l).transpose();
        r.push_back(Error(o, out.points.row(l).transpose()) / (options.inlier_fraction * std::max(views[v].face_px, 1.0)));
      }
      if (r.empty()) continue;
      std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
      if (r[r.size() / 2] > options.bad_view_factor) {
        use[v] = false;
        --in_use;
        dropped = true;
        out.dropped_views.push_back(views[v].name);
      }
    }
    if (!dropped) break;
  }
  return out;
}

}  // namespace facerig::recon
