#include "recon/rig/example_rig.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "common/base/log.h"
#include "common/base/parallel.h"
#include "common/base/time.h"
#include "recon/register/similarity.h"
#include "recon/rig/bounded_ls.h"
#include "recon/transfer/deformation_transfer.h"

namespace facerig::recon {

Status RigOptions::Check() const {
  auto bad = [](const std::string& m) { return Status(MakeError(ErrorCode::kInvalidArgument, "rig options: " + m)); };
  if (iterations < 0 || iterations > 50) return bad("iterations must be in [0, 50]");
  if (!(beta > 0)) return bad("beta must be > 0");
  if (!(gamma_mm2 >= 0)) return bad("gamma_mm2 must be >= 0");
  if (!(schedule > 0 && schedule <= 1)) return bad("schedule must be in (0, 1]");
  if (!(beta_floor >= 0)) return bad("beta_floor must be >= 0");
  if (!(kappa > 0)) return bad("kappa must be > 0");
  if (!(m_ref > 0)) return bad("m_ref must be > 0");
  if (!(stable_max_mm > 0)) return bad("stable_max_mm must be > 0");
  return OkStatus();
}

const char* RigPriorName(RigPrior p) {
  switch (p) {
    case RigPrior::kBest:
      return "best";
    case RigPrior::kTransfer:
      return "transfer";
    case RigPrior::kAdditive:
      return "additive";
  }
  return "?";
}

Eigen::MatrixXd RigResult::Evaluate(const Eigen::VectorXd& w) const {
  Eigen::MatrixXd X = neutral;
  for (int i = 0; i < static_cast<int>(delta.size()) && i < w.size(); ++i) {
    if (w[i] != 0) X += w[i] * delta[i];
  }
  return X;
}

std::vector<int> StableVertices(const Template& tmpl, const GenericRig& g, double max_mm) {
  const int nv = tmpl.num_vertices();
  Eigen::VectorXd moved = Eigen::VectorXd::Zero(nv);
  for (const auto& d : g.delta) moved = moved.cwiseMax(d.rowwise().norm());
  std::vector<int> s;
  for (int v = 0; v < nv; ++v) {
    if (moved[v] <= max_mm) s.push_back(v);
  }
  return s;
}

namespace {

Eigen::MatrixXd Rows(const Eigen::MatrixXd& V, const std::vector<int>& idx) {
  Eigen::MatrixXd R(static_cast<Eigen::Index>(idx.size()), 3);
  for (size_t k = 0; k < idx.size(); ++k) R.row(static_cast<Eigen::Index>(k)) = V.row(idx[k]);
  return R;
}

// The weight step (header) for shapes `delta` (51, each #V by 3): `alpha` (m by 51) in place, starting
// from its value; the face-mean residual of each expression in `residual` if non-null.
Status FitWeights(const std::vector<Eigen::MatrixXd>& delta, const std::vector<Eigen::MatrixXd>& S,
                  const Eigen::MatrixXd& S0, const std::vector<int>& face, const Eigen::MatrixXd& nominal, double gamma,
                  const std::vector<std::string>& names, Eigen::MatrixXd* alpha, std::vector<double>* residual) {
  const double nface = static_cast<double>(face.size());
  const int m = static_cast<int>(S.size());
  Eigen::MatrixXd D(3 * face.size(), kRigExpressions);
  for (int i = 0; i < kRigExpressions; ++i) {
    for (size_t k = 0; k < face.size(); ++k) {
      D.block(3 * static_cast<Eigen::Index>(k), i, 3, 1) = delta[i].row(face[k]).transpose();
    }
  }
  Eigen::MatrixXd H = D.transpose() * D / nface;
  H.diagonal().array() += gamma + 1e-9;
  if (residual) residual->assign(m, 0.0);
  for (int j = 0; j < m; ++j) {
    Eigen::VectorXd r(3 * face.size());
    for (size_t k = 0; k < face.size(); ++k) {
      r.segment<3>(3 * static_cast<Eigen::Index>(k)) = (S[j].row(face[k]) - S0.row(face[k])).transpose();
    }
    Eigen::VectorXd gv = D.transpose() * r / nface + gamma * nominal.row(j).transpose();
    auto a = SolveBoundedQuadratic(H, gv, alpha->row(j).transpose(), 0.0, 1.0);
    if (!a.ok()) return a.error().WithContext(fmt::format("rig: weights of {}", names[j]));
    alpha->row(j) = a->transpose();
    if (residual) {
      const Eigen::VectorXd e = r - D * *a;
      double sum = 0;
      for (size_t k = 0; k < face.size(); ++k) sum += e.segment<3>(3 * static_cast<Eigen::Index>(k)).norm();
      (*residual)[j] = sum / nface;
    }
  }
  return OkStatus();
}

}  // namespace

Result<RigResult> RigSubject(const Template& tmpl, const GenericRig& g, const std::vector<RigExpression>& in,
                             const Eigen::MatrixXd& nominal, const RigOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  Stopwatch sw;
  const int nv = tmpl.num_vertices();
  const Eigen::MatrixXi& F = tmpl.mesh.F;
  const int nf = static_cast<int>(F.rows());
  if (g.delta.size() != static_cast<size_t>(kRigExpressions) || g.neutral.rows() != nv) {
    return MakeError(ErrorCode::kInvalidArgument, "rig: the generic rig does not match the template");
  }
  // Inputs: one neutral, distinct names, template topology.
  int neutral = -1;
  std::set<std::string> seen;
  for (size_t k = 0; k < in.size(); ++k) {
    if (!seen.insert(in[k].name).second) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("rig: expression '{}' given twice", in[k].name));
    }
    if (in[k].V.rows() != nv || in[k].V.cols() != 3) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("rig: {} has {} vertices, the template {} (a TU mesh of another topology?)",
                                   in[k].name, in[k].V.rows(), nv));
    }
    if (!in[k].V.allFinite())
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("rig: {} has NaN vertices", in[k].name));
    if (in[k].name == "neutral") neutral = static_cast<int>(k);
  }
  if (neutral < 0) return MakeError(ErrorCode::kInvalidArgument, "rig: the subject has no neutral expression");
  const int m = static_cast<int>(in.size()) - 1;
  if (m < 1) return MakeError(ErrorCode::kInvalidArgument, "rig: needs the neutral and at least one other expression");
  if (nominal.rows() != m || nominal.cols() != kRigExpressions) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("rig: nominal weights are {} by {}, expected {} by {}",
                                                              nominal.rows(), nominal.cols(), m, kRigExpressions));
  }
  RigResult res;
  std::vector<Eigen::MatrixXd> S;  // captured expressions, aligned
  for (size_t k = 0; k < in.size(); ++k) {
    if (static_cast<int>(k) == neutral) continue;
    res.expressions.push_back(in[k].name);
    S.push_back(in[k].V);
  }
  const std::vector<int> stable = StableVertices(tmpl, g, o.stable_max_mm);
  res.stable_vertices = static_cast<int>(stable.size());
  if (stable.size() < 100) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("rig: only {} stable vertices (raise --stable-max-mm)", stable.size()));
  }
  Eigen::MatrixXd S0 = in[neutral].V;
  if (o.align) {
    S0 = FitSimilarity(S0, g.neutral, {}, false).Apply(S0);
    const Eigen::MatrixXd S0s = Rows(S0, stable);
    for (auto& Sj : S) {
      Similarity T = FitSimilarityRobust(Rows(Sj, stable), S0s, {}, 0.5, nullptr, false);
      Sj = T.Apply(Sj);
    }
  }
  for (const auto& Sj : S) {
    res.align_rms_mm.push_back(std::sqrt((Rows(Sj, stable) - Rows(S0, stable)).rowwise().squaredNorm().mean()));
  }
  res.neutral = S0;
  res.nominal = nominal;

  // The generic shapes carried onto the subject, and their per-triangle prior weights.
  auto dt = DeformationTransfer::Create(g.neutral, S0, F);
  if (!dt.ok()) return dt.error().WithContext("rig");
  auto poisson = EdgePoisson::Create(S0, F);
  if (!poisson.ok()) return poisson.error().WithContext("rig");
  const Eigen::MatrixXd E0 = poisson->Edges(S0);
  const Eigen::MatrixXd G0 = poisson->Edges(g.neutral);
  std::vector<Eigen::MatrixXd> Bstar(kRigExpressions), Xstar(kRigExpressions), Btransfer(kRigExpressions);
  Eigen::MatrixXd W(nf, kRigExpressions);  // w_i,t
  std::vector<Status> errs(kRigExpressions);
  const bool want_transfer = o.prior != RigPrior::kAdditive;
  ParallelFor(
      kRigExpressions,
      [&](int i) {
        if (want_transfer) {
          auto b = dt->Transfer(g.neutral + g.delta[i]);
          if (!b.ok()) {
            errs[i] = b.error();
            return;
          }
          Btransfer[i] = std::move(*b);
        }
        const Eigen::MatrixXd Ed = poisson->Edges(g.delta[i]);
        for (int t = 0; t < nf; ++t) {
          double ref = std::sqrt(G0.row(2 * t).squaredNorm() + G0.row(2 * t + 1).squaredNorm());
          double mv = std::sqrt(Ed.row(2 * t).squaredNorm() + Ed.row(2 * t + 1).squaredNorm()) /
                      (o.m_ref * std::max(ref, 1e-9));
          W(t, i) = std::pow((1 + mv) / (o.kappa + mv), 2);
        }
      },
      o.threads);
  for (const auto& e : errs) {
    if (!e.ok()) return e.error().WithContext("rig: deformation transfer");
  }
  // Face vertices for the weight step.
  const std::vector<int>& face = tmpl.face_vertices;
  const double nface = static_cast<double>(face.size());

  // The prior: each candidate's shapes with fitted weights against the captures (header).
  auto prior_residual = [&](const std::vector<Eigen::MatrixXd>& B) -> Result<double> {
    std::vector<Eigen::MatrixXd> d(kRigExpressions);
    for (int i = 0; i < kRigExpressions; ++i) d[i] = B[i] - S0;
    Eigen::MatrixXd a = nominal;
    std::vector<double> r;
    FR_RETURN_IF_ERROR(FitWeights(d, S, S0, face, nominal, o.gamma_mm2, res.expressions, &a, &r));
    double s = 0;
    for (double x : r) s += x / static_cast<double>(r.size());
    return s;
  };
  std::vector<Eigen::MatrixXd> Badditive(kRigExpressions);
  for (int i = 0; i < kRigExpressions; ++i) Badditive[i] = S0 + g.delta[i];
  res.prior_residual_transfer_mm = res.prior_residual_additive_mm = std::nan("");
  if (o.prior == RigPrior::kBest) {
    FR_ASSIGN_OR_RETURN(res.prior_residual_transfer_mm, prior_residual(Btransfer));
    FR_ASSIGN_OR_RETURN(res.prior_residual_additive_mm, prior_residual(Badditive));
    res.prior =
        res.prior_residual_additive_mm < res.prior_residual_transfer_mm ? RigPrior::kAdditive : RigPrior::kTransfer;
  } else {
    res.prior = o.prior;
  }
  Bstar = res.prior == RigPrior::kAdditive ? std::move(Badditive) : std::move(Btransfer);
  for (int i = 0; i < kRigExpressions; ++i) Xstar[i] = poisson->Edges(Bstar[i]) - E0;
  std::vector<Eigen::MatrixXd> R(m);
  for (int j = 0; j < m; ++j) R[j] = poisson->Edges(S[j]) - E0;

  Eigen::MatrixXd alpha = nominal;  // m by 51
  std::vector<Eigen::MatrixXd> X(kRigExpressions, Eigen::MatrixXd::Zero(2 * nf, 3));
  double beta = o.beta, gamma = o.gamma_mm2;

  auto blendshape_step = [&]() -> Status {
    const Eigen::MatrixXd A = alpha.transpose();  // 51 by m
    const Eigen::MatrixXd AAt = A * A.transpose();
    ParallelFor(
        nf,
        [&](int t) {
          Eigen::MatrixXd M = AAt;
          M.diagonal() += beta * W.row(t).transpose();
          Eigen::MatrixXd rhs(kRigExpressions, 6);
          Eigen::MatrixXd Rt(m, 6);
          for (int j = 0; j < m; ++j) {
            Rt.block(j, 0, 1, 3) = R[j].row(2 * t);
            Rt.block(j, 3, 1, 3) = R[j].row(2 * t + 1);
          }
          rhs = A * Rt;
          for (int i = 0; i < kRigExpressions; ++i) {
            rhs.block(i, 0, 1, 3) += beta * W(t, i) * Xstar[i].row(2 * t);
            rhs.block(i, 3, 1, 3) += beta * W(t, i) * Xstar[i].row(2 * t + 1);
          }
          Eigen::MatrixXd sol = M.llt().solve(rhs);
          for (int i = 0; i < kRigExpressions; ++i) {
            X[i].row(2 * t) = sol.block(i, 0, 1, 3);
            X[i].row(2 * t + 1) = sol.block(i, 3, 1, 3);
          }
        },
        o.threads);
    res.delta.assign(kRigExpressions, Eigen::MatrixXd());
    std::vector<Status> se(kRigExpressions);
    ParallelFor(
        kRigExpressions,
        [&](int i) {
          auto b = poisson->Solve(E0 + X[i], Bstar[i]);
          if (!b.ok()) {
            se[i] = b.error();
            return;
          }
          res.delta[i] = *b - S0;
        },
        o.threads);
    for (const auto& e : se) {
      if (!e.ok()) return e;
    }
    return OkStatus();
  };

  auto weight_step = [&]() -> Status {
    return FitWeights(res.delta, S, S0, face, nominal, gamma, res.expressions, &alpha, nullptr);
  };

  if (Status s = blendshape_step(); !s.ok()) return s.error().WithContext("rig");
  for (int it = 0; it < o.iterations; ++it) {
    FR_RETURN_IF_ERROR(weight_step());
    beta = std::max(beta * o.schedule, std::min(o.beta, o.beta_floor));
    gamma *= o.schedule;
    if (Status s = blendshape_step(); !s.ok()) return s.error().WithContext("rig");
  }
  // Final weights for the final blendshapes.
  if (o.iterations > 0) {
    FR_RETURN_IF_ERROR(weight_step());
  }
  res.weights = alpha;
  for (int j = 0; j < m; ++j) {
    Eigen::MatrixXd fit = res.Evaluate(alpha.row(j).transpose());
    double sum = 0, mx = 0;
    for (int v : face) {
      double e = (fit.row(v) - S[j].row(v)).norm();
      sum += e;
      mx = std::max(mx, e);
    }
    res.residual_mm.push_back(sum / nface);
    res.residual_max_mm.push_back(mx);
  }
  res.seconds = sw.s();
  return res;
}

}  // namespace facerig::recon
