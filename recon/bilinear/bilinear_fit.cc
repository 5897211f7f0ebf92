#include "recon/bilinear/bilinear_fit.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <cmath>

#include "recon/register/similarity.h"
#include "recon/rig/bounded_ls.h"

namespace facerig::recon {

Status FitOptions::Check() const {
  if (identity_rank < 0) return MakeError(ErrorCode::kInvalidArgument, "fit: identity rank must be >= 0");
  if (iterations < 1) return MakeError(ErrorCode::kInvalidArgument, "fit: iterations must be >= 1");
  if (!(prior_mm2 >= 0)) return MakeError(ErrorCode::kInvalidArgument, "fit: prior must be >= 0");
  return OkStatus();
}

Result<MaskedCore> MakeMaskedCore(const BilinearModel& m, const std::vector<int>& mask_in, int identity_rank) {
  MaskedCore mc;
  mc.k = identity_rank == 0 ? m.rank() : identity_rank;
  if (mc.k < 1 || mc.k > m.rank()) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("fit: identity rank {} is outside 1..{}, the model's "
                                                              "(--identity-rank)",
                                                              mc.k, m.rank()));
  }
  mc.mask = mask_in;
  if (mc.mask.empty()) {
    for (int v = 0; v < m.vertices; ++v) mc.mask.push_back(v);
  }
  for (int v : mc.mask) {
    if (v < 0 || v >= m.vertices) return MakeError(ErrorCode::kInvalidArgument, "fit: mask vertex outside the model");
  }
  const int nm = static_cast<int>(mc.mask.size());
  const int64_t n3 = 3 * static_cast<int64_t>(m.vertices);
  mc.Cm.assign(kModelExpressions, Eigen::MatrixXd(3 * nm, mc.k));
  for (int e = 0; e < kModelExpressions; ++e) {
    for (int i = 0; i < nm; ++i) {
      for (int c = 0; c < 3; ++c) {
        mc.Cm[e].row(3 * i + c) = m.core.row(e * n3 + 3 * mc.mask[i] + c).head(mc.k).cast<double>();
      }
    }
    if (e > 0) mc.Cm[e] -= mc.Cm[0];
  }
  return mc;
}

Result<FitResult> FitBilinear(const BilinearModel& m, const Eigen::MatrixXd& Y, const std::vector<int>& mask,
                              const FitOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  FR_ASSIGN_OR_RETURN(auto mc, MakeMaskedCore(m, mask, o.identity_rank));
  return FitBilinear(m, mc, Y, o);
}

Result<FitResult> FitBilinear(const BilinearModel& m, const MaskedCore& mc, const Eigen::MatrixXd& Y,
                              const FitOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  if (Y.rows() != m.vertices || Y.cols() != 3) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("fit: the mesh has {} vertices, the model {} (another topology?)", Y.rows(), m.vertices));
  }
  if (!Y.allFinite()) return MakeError(ErrorCode::kInvalidArgument, "fit: the mesh has NaN vertices");
  const int k = mc.k;
  const std::vector<int>& mask = mc.mask;
  const std::vector<Eigen::MatrixXd>& Cm = mc.Cm;
  const int nm = static_cast<int>(mask.size());
  const Eigen::VectorXd mu = m.id_mean.head(k), var = m.id_var.head(k).cwiseMax(1e-12);
  FitResult r;
  r.identity = mu;
  r.expression = Eigen::VectorXd::Zero(kModelExpressions);
  r.expression[0] = 1;
  auto fit_at_mask = [&]() {
    Eigen::MatrixXd A = Cm[0];
    for (int e = 1; e < kModelExpressions; ++e) {
      if (r.expression[e] != 0) A += r.expression[e] * Cm[e];
    }
    return A;
  };
  Eigen::MatrixXd Ym(nm, 3);
  for (int i = 0; i < nm; ++i) Ym.row(i) = Y.row(mask[i]);
  Eigen::VectorXd y(3 * nm);  // the mesh in the model's frame, flattened
  for (int it = 0; it < o.iterations; ++it) {
    // Rigid: the mesh onto the current fit.
    Eigen::VectorXd f = fit_at_mask() * r.identity;
    Eigen::MatrixXd F = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(f.data(), nm, 3);
    if (o.rigid) {
      Similarity T = FitSimilarity(Ym, F, {}, false);  // model frame <- mesh frame
      r.R = T.R.transpose();                           // mesh frame <- model frame: y = R x + t
      r.t = -(r.R * T.t);
    }
    for (int i = 0; i < nm; ++i) y.segment<3>(3 * i) = r.R.transpose() * (Ym.row(i).transpose() - r.t);
    // Identity.
    Eigen::MatrixXd A = fit_at_mask();
    Eigen::MatrixXd H = A.transpose() * A;
    Eigen::VectorXd g = A.transpose() * y;
    H.diagonal() += o.prior_mm2 * var.cwiseInverse();
    g += o.prior_mm2 * var.cwiseInverse().cwiseProduct(mu);
    r.identity = H.ldlt().solve(g);
    // Expression.
    if (o.fit_expression) {
      Eigen::MatrixXd B(3 * nm, kModelExpressions - 1);
      for (int e = 1; e < kModelExpressions; ++e) B.col(e - 1) = Cm[e] * r.identity;
      const Eigen::VectorXd base = Cm[0] * r.identity;
      Eigen::MatrixXd Hx = B.transpose() * B;
      Hx.diagonal().array() += 1e-6 * std::max(1.0, Hx.diagonal().mean());
      auto x =
          SolveBoundedQuadratic(Hx, B.transpose() * (y - base), r.expression.tail(kModelExpressions - 1), 0.0, 1.0);
      if (!x.ok()) return x.error().WithContext("fit: expression");
      r.expression.tail(kModelExpressions - 1) = *x;
    }
  }
  // The fit in the mesh's frame, all vertices.
  Eigen::MatrixXd V = m.Evaluate(
      [&] {
        Eigen::VectorXd w = Eigen::VectorXd::Zero(m.rank());
        w.head(k) = r.identity;
        return w;
      }(),
      r.expression);
  r.fitted = (V * r.R.transpose()).rowwise() + r.t.transpose();
  r.per_vertex_mm.assign(m.vertices, 0.0);
  double ss = 0, s = 0;
  for (int v : mask) {
    const double d = (r.fitted.row(v) - Y.row(v)).norm();
    r.per_vertex_mm[v] = d;
    ss += d * d;
    s += d;
  }
  r.rms_mm = std::sqrt(ss / nm);
  r.mean_mm = s / nm;
  return r;
}

}  // namespace facerig::recon
