#include "recon/register/nicp.h"

#include <Eigen/Sparse>
#include <Eigen/CholmodSupport>
#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "common/base/parallel.h"
#include "recon/geom/topology.h"

namespace facerig::recon {

Status NicpOptions::Check() const {
  if (stiffness.empty()) return MakeError(ErrorCode::kInvalidArgument, "nicp: empty stiffness schedule");
  for (size_t i = 0; i < stiffness.size(); ++i) {
    if (!(stiffness[i] > 0)) return MakeError(ErrorCode::kInvalidArgument, "nicp: stiffness must be > 0");
    if (i > 0 && stiffness[i] > stiffness[i - 1]) {
      return MakeError(ErrorCode::kInvalidArgument, "nicp: the stiffness schedule must decrease");
    }
  }
  if (!(gamma > 0) || !(length_scale_mm > 0) || landmark_weight < 0 || landmark_final < 0 || !(tangent_anchor >= 0) ||
      max_iterations < 1 || !(converge_mm > 0) || refactor_iterations < 0 || !(solve_tolerance > 0) ||
      !(solve_tolerance < 1) || !(max_distance_mm > 0) || !(max_normal_angle_deg > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "nicp: options out of range");
  }
  return OkStatus();
}

void FindCorrespondences(const Eigen::MatrixXd& V, const Eigen::MatrixXd& normals, const SurfaceIndex& scan,
                         const NicpOptions& o, Eigen::MatrixXd* targets, std::vector<char>* accepted,
                         Eigen::VectorXd* distance) {
  const int n = static_cast<int>(V.rows());
  targets->resize(n, 3);
  accepted->assign(n, 0);
  distance->setConstant(n, -1);
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180);
  ParallelFor(n, [&](int i) {
    SurfacePoint s = scan.Closest(V.row(i).transpose(), o.max_distance_mm);
    if (!s.found) {
      targets->row(i) = V.row(i);
      return;
    }
    targets->row(i) = s.point.transpose();
    (*distance)[i] = s.distance;
    bool ok = normals.row(i).dot(s.normal) >= cos_max && !(o.reject_boundary && s.on_boundary);
    (*accepted)[i] = ok;
  }, o.threads);
}

namespace {
using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Conjugate gradients on A X = B (A SPD, #m by #m; B, X #m by k, one independent CG per column), from
// the X given, preconditioned by the factor of a nearby matrix. Every column stops at
// |B - A X| <= tolerance |B|. Returns the iterations when every column converged within `max_iterations`,
// else minus the iterations spent (X is then left at the last iterate; the caller solves directly).
template <typename Factor>
int PreconditionedCg(const Eigen::SparseMatrix<double>& A, const Factor& P, const Eigen::MatrixXd& B, double tolerance,
                     int max_iterations, Eigen::MatrixXd* X) {
  const Eigen::Index k = B.cols();
  if (X->rows() != B.rows() || X->cols() != k) return 0;
  Eigen::MatrixXd R = B - A * *X;
  Eigen::ArrayXd goal(k), rz(k);
  for (Eigen::Index c = 0; c < k; ++c) goal[c] = tolerance * std::max(B.col(c).norm(), 1e-300);
  auto converged = [&]() {
    for (Eigen::Index c = 0; c < k; ++c) {
      if (R.col(c).norm() > goal[c]) return false;
    }
    return true;
  };
  if (converged()) return 1;
  Eigen::MatrixXd Z = P.solve(R);
  Eigen::MatrixXd D = Z;
  for (Eigen::Index c = 0; c < k; ++c) rz[c] = R.col(c).dot(Z.col(c));
  for (int it = 1; it <= max_iterations; ++it) {
    const Eigen::MatrixXd Q = A * D;
    for (Eigen::Index c = 0; c < k; ++c) {
      const double dq = D.col(c).dot(Q.col(c));
      if (!(dq > 0)) continue;  // this column is solved (or A is not SPD along it)
      const double a = rz[c] / dq;
      X->col(c) += a * D.col(c);
      R.col(c) -= a * Q.col(c);
    }
    if (converged()) return it;
    Z = P.solve(R);
    for (Eigen::Index c = 0; c < k; ++c) {
      const double rz_new = R.col(c).dot(Z.col(c));
      const double b = rz[c] > 0 ? rz_new / rz[c] : 0.0;
      D.col(c) = Z.col(c) + b * D.col(c);
      rz[c] = rz_new;
    }
  }
  return -max_iterations;
}
}  // namespace

Result<NicpResult> NonRigidIcp(const NicpInput& in, const NicpOptions& o) {
  if (Status s = o.Check(); !s.ok()) return s.error();
  if (!in.V || !in.F || !in.scan) return MakeError(ErrorCode::kInvalidArgument, "nicp: missing input");
  const Eigen::MatrixXd& V0 = *in.V;
  const int n = static_cast<int>(V0.rows());
  const int L = static_cast<int>(in.landmark_vertices.size());
  if (in.landmark_targets.rows() != L) return MakeError(ErrorCode::kInvalidArgument, "nicp: landmark count mismatch");
  Eigen::VectorXd region = in.vertex_weight.size() == n ? in.vertex_weight : Eigen::VectorXd::Ones(n);
  Eigen::VectorXd lw = in.landmark_weights.size() == L ? in.landmark_weights : Eigen::VectorXd::Ones(L);

  // Normalised homogeneous template coordinates.
  const Eigen::RowVector3d centroid = V0.colwise().mean();
  const double s = o.length_scale_mm;
  Eigen::MatrixXd D(n, 4);
  D.leftCols(3) = (V0.rowwise() - centroid) / s;
  D.col(3).setOnes();
  const Eigen::MatrixXi E = UniqueEdges(*in.F);
  const double g2 = o.gamma * o.gamma;

  // Matrix assembly in a fixed pattern: per vertex a full 4x4 block, per edge two diagonal 4x4
  // blocks; the data weights only change values.
  auto assemble = [&](double alpha, double beta, const Eigen::VectorXd& w, Eigen::SparseMatrix<double>* A) {
    std::vector<Eigen::Triplet<double>> T;
    T.reserve(static_cast<size_t>(n) * 16 + static_cast<size_t>(E.rows()) * 16);
    Eigen::VectorXd diag = Eigen::VectorXd::Zero(n);  // stiffness degree
    for (int e = 0; e < E.rows(); ++e) {
      int i = E(e, 0), j = E(e, 1);
      diag[i] += 1;
      diag[j] += 1;
      for (int k = 0; k < 4; ++k) {
        double g = alpha * (k == 3 ? g2 : 1.0);
        T.emplace_back(4 * i + k, 4 * j + k, -g);
        T.emplace_back(4 * j + k, 4 * i + k, -g);
      }
    }
    std::vector<double> lmw(n, 0.0);
    for (int l = 0; l < L; ++l) lmw[in.landmark_vertices[l]] += beta * lw[l];
    for (int i = 0; i < n; ++i) {
      double wi = w[i] + lmw[i] + o.tangent_anchor;
      for (int a = 0; a < 4; ++a) {
        for (int b = 0; b < 4; ++b) {
          double v = wi * D(i, a) * D(i, b);
          if (a == b) v += alpha * diag[i] * (a == 3 ? g2 : 1.0) + 1e-12;
          T.emplace_back(4 * i + a, 4 * i + b, v);
        }
      }
    }
    A->resize(4 * n, 4 * n);
    A->setFromTriplets(T.begin(), T.end());
  };

  NicpResult r;
  Eigen::MatrixXd V = V0;
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> solver;
  // Nested dissection (METIS) instead of CHOLMOD's default AMD: on a surface mesh's graph it leaves
  // less fill (the 11k-vertex template: nnz(L) 4.4 M against 6.0 M, 1.0 against 2.5 GFlop).
  solver.cholmod().nmethods = 1;
  solver.cholmod().method[0].ordering = CHOLMOD_METIS;
  bool analysed = false;
  Eigen::MatrixXd X;  // the last solution, #4n by 3 (normalised units): the warm start
  Eigen::MatrixXd targets;
  Eigen::VectorXd dist;
  std::vector<char> acc;
  const int levels = static_cast<int>(o.stiffness.size());
  for (int level = 0; level < levels; ++level) {
    const double alpha = o.stiffness[level];
    const double f = levels > 1 ? double(level) / (levels - 1) : 1.0;
    const double beta = o.landmark_weight + f * (o.landmark_final - o.landmark_weight);
    for (int step = 0; step < o.max_iterations; ++step) {
      auto t0 = Clock::now();
      Eigen::MatrixXd N = VertexNormals(V, *in.F);
      FindCorrespondences(V, N, *in.scan, o, &targets, &acc, &dist);
      r.seconds_closest += Since(t0);
      t0 = Clock::now();
      Eigen::VectorXd w(n);
      for (int i = 0; i < n; ++i) w[i] = acc[i] ? region[i] : 0.0;
      Eigen::SparseMatrix<double> A;
      assemble(alpha, beta, w, &A);
      auto factorize = [&]() -> Status {
        if (!analysed) {
          solver.analyzePattern(A);
          if (solver.info() != Eigen::Success) {
            // METIS missing from this CHOLMOD build: its default choice (AMD) instead.
            solver.cholmod().nmethods = 0;
            solver.analyzePattern(A);
          }
          analysed = true;
        }
        solver.factorize(A);
        ++r.factorizations;
        if (solver.info() != Eigen::Success) {
          return MakeError(ErrorCode::kInternal, fmt::format("nicp: factorisation failed at stiffness {}", alpha));
        }
        return OkStatus();
      };
      Eigen::MatrixXd B = Eigen::MatrixXd::Zero(4 * n, 3);
      for (int i = 0; i < n; ++i) {
        if (w[i] > 0) {
          Eigen::RowVector3d u = (targets.row(i) - centroid) / s;
          for (int a = 0; a < 4; ++a) B.row(4 * i + a) += w[i] * D(i, a) * u;
        }
      }
      if (o.tangent_anchor > 0) {
        for (int i = 0; i < n; ++i) {
          Eigen::RowVector3d a = V0.row(i);
          if (acc[i]) a += N.row(i) * N.row(i).dot(targets.row(i) - V0.row(i));
          const Eigen::RowVector3d u = (a - centroid) / s;
          for (int k = 0; k < 4; ++k) B.row(4 * i + k) += o.tangent_anchor * D(i, k) * u;
        }
      }
      for (int l = 0; l < L; ++l) {
        int i = in.landmark_vertices[l];
        Eigen::RowVector3d u = (in.landmark_targets.row(l) - centroid) / s;
        for (int a = 0; a < 4; ++a) B.row(4 * i + a) += beta * lw[l] * D(i, a) * u;
      }
      // A level's first step factorises; its later steps differ only where a correspondence was
      // accepted or dropped, so the level's factor preconditions conjugate gradients from the last
      // solution, and a new factor is made only when they do not converge within the cap.
      bool solved = false;
      if (step > 0 && o.refactor_iterations > 0) {
        int it = PreconditionedCg(A, solver, B, o.solve_tolerance, o.refactor_iterations, &X);
        r.cg_iterations += std::abs(it);
        solved = it > 0;
      }
      if (!solved) {
        if (Status fs = factorize(); !fs.ok()) return fs.error();
        X = solver.solve(B);
      }
      Eigen::MatrixXd Vn(n, 3);
      for (int i = 0; i < n; ++i) Vn.row(i) = D.row(i) * X.middleRows(4 * i, 4);
      Vn = (Vn * s).rowwise() + centroid;
      double motion = (Vn - V).rowwise().norm().maxCoeff();
      V = Vn;
      r.seconds_solve += Since(t0);
      ++r.steps;
      if (in.progress) in.progress(level, step, motion);
      if (motion < o.converge_mm) break;
    }
  }
  Eigen::MatrixXd N = VertexNormals(V, *in.F);
  FindCorrespondences(V, N, *in.scan, o, &targets, &acc, &dist);
  r.V = V;
  r.residual_mm = dist;
  r.inlier = acc;
  return r;
}

}  // namespace facerig::recon
