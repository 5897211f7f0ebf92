#include "recon/calib/camera_check.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <set>

#include "common/base/stats.h"

namespace facerig::recon {
namespace {
constexpr double kPi = 3.14159265358979323846;

Eigen::Matrix3d Exp(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

RigCamera Perturbed(const RigCamera& c, const Eigen::Matrix<double, 6, 1>& p) {
  RigCamera out = c;
  const Eigen::Vector3d C = c.Center() + p.tail<3>();
  out.R = Exp(p.head<3>()) * c.R;
  out.t = -out.R * C;
  return out;
}

// Step 1 of the header: the point nearest the rays of `views` (those not skipped).
bool Triangulate(const std::vector<RigCamera>& cams, const std::vector<const TrackView*>& views, Eigen::Vector3d* X) {
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (int pass = 0; pass < 2; ++pass) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (const TrackView* v : views) {
      const RigCamera& c = cams[v->camera];
      const Eigen::Vector3d d = c.PixelRay(v->pixel), C = c.Center();
      const double w = pass == 0 ? 1.0 : 1.0 / std::max(1e-6, (x - C).squaredNorm());
      const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
      A += w * P;
      b += w * P * C;
    }
    const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A, Eigen::EigenvaluesOnly).eigenvalues();
    if (!(ev(0) > 1e-9 * ev(2))) return false;  // parallel rays
    x = A.ldlt().solve(b);
  }
  for (const TrackView* v : views) {
    if (cams[v->camera].ToCamera(x).z() <= 0) return false;
  }
  *X = x;
  return true;
}

// Steps 2-4 for one camera on its (X, pixel) pairs.
void Resect(const RigCamera& prev, const std::vector<Eigen::Vector3d>& X, const std::vector<Eigen::Vector2d>& px,
            const CameraCheckOptions& o, CameraCheck* out) {
  const int n = static_cast<int>(X.size());
  auto residuals = [&](const RigCamera& c, Eigen::VectorXd* r) {
    r->resize(2 * n);
    for (int i = 0; i < n; ++i) {
      Eigen::Vector2d p;
      if (!c.Project(X[i], &p)) p = px[i] + Eigen::Vector2d(1e3, 1e3);  // behind: a large residual
      r->segment<2>(2 * i) = p - px[i];
    }
  };
  auto median_norm = [&](const Eigen::VectorXd& r) {
    std::vector<double> e(n);
    for (int i = 0; i < n; ++i) e[i] = r.segment<2>(2 * i).norm();
    return UpperMedian(e);
  };
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  // The prior's information: rotation in rad, centre in mm.
  Vec6 prior;
  prior << Eigen::Vector3d::Constant(1 / std::pow(o.prior_deg * kPi / 180, 2)),
      Eigen::Vector3d::Constant(1 / (o.prior_mm * o.prior_mm));
  Vec6 p = Vec6::Zero();
  Eigen::VectorXd r;
  residuals(prev, &r);
  out->residual_px = median_norm(r);
  Eigen::VectorXd w(n);
  auto set_weights = [&](const Eigen::VectorXd& res) {
    const double k = std::max(0.5, 3 * 1.4826 * median_norm(res));
    for (int i = 0; i < n; ++i) {
      const double e = res.segment<2>(2 * i).norm();
      w(i) = e <= k ? 1.0 : k / e;
    }
  };
  auto data_cost = [&](const Eigen::VectorXd& res) {
    double c = 0;
    for (int i = 0; i < n; ++i) c += w(i) * res.segment<2>(2 * i).squaredNorm();
    return c;
  };
  double s2 = 1;  // the data's variance (px^2), re-estimated from the weighted residuals
  auto scale = [&] {
    double wsum = 0;
    for (int i = 0; i < n; ++i) wsum += w(i);
    s2 = std::max(1e-6, data_cost(r) / std::max(1.0, 2 * wsum - 6));
  };
  auto cost = [&](const Eigen::VectorXd& res, const Vec6& q) {
    return data_cost(res) / s2 + q.dot(prior.cwiseProduct(q));
  };
  Mat6 JtWJ;
  auto normal_equations = [&](const Vec6& at, const Eigen::VectorXd& r0, Vec6* g) {
    Eigen::MatrixXd J(2 * n, 6);
    for (int k = 0; k < 6; ++k) {
      Vec6 q = at;
      const double h = k < 3 ? 1e-7 : 1e-4;  // rad, mm
      q(k) += h;
      Eigen::VectorXd rk;
      residuals(Perturbed(prev, q), &rk);
      J.col(k) = (rk - r0) / h;
    }
    JtWJ.setZero();
    g->setZero();
    for (int i = 0; i < n; ++i) {
      const auto Ji = J.middleRows<2>(2 * i);
      JtWJ += w(i) * Ji.transpose() * Ji;
      *g += w(i) * Ji.transpose() * r0.segment<2>(2 * i);
    }
  };
  set_weights(r);
  scale();
  double lambda = 1e-3;
  for (int it = 0; it < o.max_iterations; ++it) {
    Vec6 g;
    normal_equations(p, r, &g);
    Mat6 H = JtWJ / s2;
    H.diagonal() += prior;
    const Vec6 grad = g / s2 + prior.cwiseProduct(p);
    const double c0 = cost(r, p);
    bool accepted = false;
    Vec6 step = Vec6::Zero();
    for (int tries = 0; tries < 10 && !accepted; ++tries) {
      Mat6 Hl = H;
      Hl.diagonal() *= 1 + lambda;
      step = -Hl.ldlt().solve(grad);
      if (!step.allFinite()) break;
      Eigen::VectorXd rn;
      residuals(Perturbed(prev, p + step), &rn);
      if (cost(rn, p + step) < c0) {
        p += step;
        r = rn;
        lambda = std::max(1e-7, lambda / 10);
        accepted = true;
      } else {
        lambda *= 10;
      }
    }
    if (!accepted) break;
    set_weights(r);
    scale();
    if (step.head<3>().norm() < 1e-9 && step.tail<3>().norm() < 1e-6) break;
  }
  Vec6 g;
  normal_equations(p, r, &g);
  Mat6 H = JtWJ / s2;
  H.diagonal() += prior;
  const Mat6 cov = H.inverse();
  out->refit_px = median_norm(r);
  // The image motion: previous against refitted pose, over the camera's points.
  const RigCamera now = Perturbed(prev, p);
  std::vector<double> motion, range;
  for (int i = 0; i < n; ++i) {
    Eigen::Vector2d a, b;
    if (prev.Project(X[i], &a) && now.Project(X[i], &b)) motion.push_back((a - b).norm());
    range.push_back((X[i] - prev.Center()).norm());
  }
  out->image_motion_px = motion.empty() ? 0.0 : UpperMedian(motion);
  out->range_mm = UpperMedian(range);
  out->threshold_px = prev.fx * std::min(std::tan(o.moved_deg * kPi / 180), o.moved_mm / out->range_mm);
  const Eigen::Vector3d dw = p.head<3>(), dc = p.tail<3>();
  out->moved_deg = dw.norm() * 180 / kPi;
  out->moved_mm = dc.norm();
  auto along = [](const Eigen::Matrix3d& S, const Eigen::Vector3d& v) {
    if (v.norm() < 1e-12) return std::sqrt(S.trace() / 3);
    const Eigen::Vector3d u = v.normalized();
    return std::sqrt(std::max(0.0, u.dot(S * u)));
  };
  out->moved_sd_deg = along(cov.topLeftCorner<3, 3>(), dw) * 180 / kPi;
  out->moved_sd_mm = along(cov.bottomRightCorner<3, 3>(), dc);
}
}  // namespace

Status CameraCheckOptions::Check() const {
  if (!(moved_mm > 0) || !(moved_deg > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "camera check: --moved-mm and --moved-deg must be > 0");
  }
  if (min_other_views < 2) return MakeError(ErrorCode::kInvalidArgument, "camera check: min_other_views must be >= 2");
  if (min_points < 6) return MakeError(ErrorCode::kInvalidArgument, "camera check: min_points must be >= 6");
  if (!(prior_mm > 0) || !(prior_deg > 0) || max_iterations < 1) {
    return MakeError(ErrorCode::kInvalidArgument, "camera check: prior_mm, prior_deg and max_iterations must be > 0");
  }
  return OkStatus();
}

Result<std::vector<CameraCheck>> CheckCameras(const std::vector<RigCamera>& previous, const std::vector<Track>& tracks,
                                              const CameraCheckOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  const int nc = static_cast<int>(previous.size());
  std::vector<std::vector<int>> tracks_of(nc);  // camera -> tracks it is on
  for (size_t t = 0; t < tracks.size(); ++t) {
    for (const TrackView& v : tracks[t]) {
      if (v.camera < 0 || v.camera >= nc) {
        return MakeError(ErrorCode::kInvalidArgument,
                         fmt::format("camera check: track {} names camera {} of {}", t, v.camera, nc));
      }
      tracks_of[v.camera].push_back(static_cast<int>(t));
    }
  }
  std::set<int> excluded;
  std::vector<CameraCheck> out;
  for (;;) {
    out.assign(nc, CameraCheck{});
    for (int c = 0; c < nc; ++c) {
      CameraCheck& r = out[c];
      r.camera = c;
      std::vector<Eigen::Vector3d> X;
      std::vector<Eigen::Vector2d> px;
      for (int t : tracks_of[c]) {
        std::vector<const TrackView*> others;
        const TrackView* own = nullptr;
        for (const TrackView& v : tracks[t]) {
          if (v.camera == c) {
            own = &v;
          } else if (!excluded.count(v.camera)) {
            others.push_back(&v);
          }
        }
        if (!own || static_cast<int>(others.size()) < o.min_other_views) continue;
        Eigen::Vector3d x;
        if (!Triangulate(previous, others, &x)) continue;
        X.push_back(x);
        px.push_back(own->pixel);
      }
      r.points = static_cast<int>(X.size());
      if (r.points < o.min_points) continue;
      Resect(previous[c], X, px, o, &r);
      r.moved = r.image_motion_px > r.threshold_px;
    }
    int worst = -1;
    double worst_score = 0;
    for (const CameraCheck& r : out) {
      if (!r.moved || excluded.count(r.camera)) continue;
      const double score = r.image_motion_px / r.threshold_px;
      if (score > worst_score) worst_score = score, worst = r.camera;
    }
    if (worst < 0) break;
    excluded.insert(worst);
  }
  return out;
}

}  // namespace facerig::recon
