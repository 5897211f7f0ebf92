#include "recon/register/model_fit.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "common/base/parallel.h"
#include "recon/geom/topology.h"

namespace facerig::recon {

Status ModelFitOptions::Check() const {
  if (modes < 0 || iterations < 1 || !(data_sigma_mm > 0) || !(landmark_sigma_mm > 0) || !(max_distance_mm > 0) ||
      !(max_normal_angle_deg > 0) || !(robust_scale_mm >= 0) || !(head_neck_weight >= 0) ||
      !(head_neck_margin_mm >= 0) || !(gate_mm >= 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "model fit: options out of range");
  }
  return OkStatus();
}

Eigen::MatrixXd LinearShapeModel::Shape(const Eigen::VectorXd& c) const {
  Eigen::VectorXd dv = basis * c.head(basis.cols());
  if (sparse.cols() > 0) dv += sparse * c.tail(sparse.cols());
  return mean + Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(dv.data(), mean.rows(), 3);
}

namespace {

// argmin 0.5 x^T H x - g^T x subject to lo_k <= x_k <= hi_k for k < lo.size() (the rest free); H
// symmetric positive definite. Primal active set: bind the variables that leave their box, release
// a bound one whose multiplier has the wrong sign, until the KKT conditions hold.
Eigen::VectorXd SolveBoxed(const Eigen::MatrixXd& H, const Eigen::VectorXd& g, const Eigen::VectorXd& lo,
                           const Eigen::VectorXd& hi) {
  const int u = static_cast<int>(g.size()), m = static_cast<int>(lo.size());
  std::vector<signed char> bound(m, 0);  // -1 at lo, +1 at hi, 0 free
  Eigen::VectorXd x = H.ldlt().solve(g);
  for (int pass = 0; pass < 4 * m + 4; ++pass) {
    bool changed = false;
    for (int k = 0; k < m; ++k) {
      if (bound[k] == 0 && (x[k] < lo[k] || x[k] > hi[k])) {
        bound[k] = x[k] < lo[k] ? -1 : 1;
        changed = true;
      }
    }
    if (!changed) {
      // Feasible: release the bound variable that most wants to move inside (gradient H x - g).
      const Eigen::VectorXd grad = H * x - g;
      int worst = -1;
      double most = 1e-12;
      for (int k = 0; k < m; ++k) {
        const double pull = bound[k] < 0 ? -grad[k] : bound[k] > 0 ? grad[k] : 0.0;
        if (pull > most) {
          most = pull;
          worst = k;
        }
      }
      if (worst < 0) break;
      bound[worst] = 0;
    }
    // Solve for the free variables with the bound ones held at their bounds.
    std::vector<int> free_ids;
    Eigen::VectorXd fixed = Eigen::VectorXd::Zero(u);
    for (int k = 0; k < u; ++k) {
      if (k < m && bound[k] != 0) {
        fixed[k] = bound[k] < 0 ? lo[k] : hi[k];
      } else {
        free_ids.push_back(k);
      }
    }
    const int f = static_cast<int>(free_ids.size());
    Eigen::MatrixXd Hf(f, f);
    Eigen::VectorXd gf(f);
    const Eigen::VectorXd rhs = g - H * fixed;
    for (int a = 0; a < f; ++a) {
      gf[a] = rhs[free_ids[a]];
      for (int b = 0; b < f; ++b) Hf(a, b) = H(free_ids[a], free_ids[b]);
    }
    const Eigen::VectorXd xf = Hf.ldlt().solve(gf);
    x = fixed;
    for (int a = 0; a < f; ++a) x[free_ids[a]] = xf[a];
  }
  for (int k = 0; k < m; ++k) x[k] = std::clamp(x[k], lo[k], hi[k]);
  return x;
}

}  // namespace

LinearShapeModel IdentityModel(const Template& tmpl, int modes) {
  const int n = tmpl.num_vertices();
  const int m = std::clamp(modes, 0, tmpl.num_identities());
  LinearShapeModel lm;
  lm.mean = tmpl.mesh.V;
  lm.basis.resize(3 * n, m);
  for (int k = 0; k < m; ++k) {
    Eigen::MatrixXd d = tmpl.IdentityMode(k);
    for (int i = 0; i < n; ++i) lm.basis.block<3, 1>(3 * i, k) = d.row(i).transpose();
  }
  lm.prior_mean = Eigen::VectorXd::Zero(m);
  lm.prior_sigma = Eigen::VectorXd::Ones(m);
  return lm;
}

Eigen::SparseMatrix<double> NormalField(const Template& tmpl, double support_mm, double spacing_mm, double rms_mm) {
  const Eigen::MatrixXd& X = tmpl.mesh.V;
  const int n = static_cast<int>(X.rows());
  const std::vector<int>& face = tmpl.face_vertices;
  if (face.empty() || !(support_mm > 0) || !(spacing_mm > 0) || !(rms_mm > 0)) return {};
  // Centres: farthest-point sampling of the face vertices, from the nose tip (landmark 30).
  std::vector<double> dist(face.size(), std::numeric_limits<double>::infinity());
  std::vector<int> centres;
  int next = 0;
  for (size_t k = 0; k < face.size(); ++k)
    if (face[k] == tmpl.landmarks[30]) next = static_cast<int>(k);
  while (true) {
    const int c = face[next];
    centres.push_back(c);
    double far = 0;
    for (size_t k = 0; k < face.size(); ++k) {
      dist[k] = std::min(dist[k], (X.row(face[k]) - X.row(c)).norm());
      if (dist[k] > far) {
        far = dist[k];
        next = static_cast<int>(k);
      }
    }
    if (far < spacing_mm) break;
  }
  // The field's direction: the vertex normals. (Normals smoothed at 10 mm, so that thin parts move
  // as one, lost most of the gain on the dev seeds: a wider nose moves its sides along their own
  // normals, which the smoothed ones are not.)
  const Eigen::MatrixXd N = VertexNormals(X, tmpl.mesh.F);
  const int nb = static_cast<int>(centres.size());
  std::vector<Eigen::Triplet<double>> t;
  Eigen::VectorXd psi2 = Eigen::VectorXd::Zero(n);  // sum_c psi_ic^2 per vertex
  for (int b = 0; b < nb; ++b) {
    const Eigen::RowVector3d xc = X.row(centres[b]);
    for (int i = 0; i < n; ++i) {
      const double q = (X.row(i) - xc).norm() / support_mm;
      if (q >= 1) continue;
      const double psi = std::pow(1 - q, 4) * (4 * q + 1);
      psi2[i] += psi * psi;
      const Eigen::Vector3d nn = N.row(i).transpose().normalized();
      for (int r = 0; r < 3; ++r) t.emplace_back(3 * i + r, b, psi * nn[r]);
    }
  }
  double mean_psi2 = 0;
  for (int v : face) mean_psi2 += psi2[v] / static_cast<double>(face.size());
  const double sigma = rms_mm / std::sqrt(std::max(mean_psi2, 1e-12));
  Eigen::SparseMatrix<double> modes(3 * n, nb);
  modes.setFromTriplets(t.begin(), t.end());
  modes *= sigma;
  return modes;
}

LinearShapeModel WithLocalModes(const LinearShapeModel& base, const Eigen::SparseMatrix<double>& modes) {
  if (modes.cols() == 0) return base;
  LinearShapeModel m = base;
  m.sparse = modes;
  const int m0 = base.num_modes(), nb = static_cast<int>(modes.cols());
  m.prior_mean.conservativeResize(m0 + nb);
  m.prior_mean.tail(nb).setZero();
  m.prior_sigma.conservativeResize(m0 + nb);
  m.prior_sigma.tail(nb).setOnes();
  if (base.lower.size() > 0) {
    m.lower.conservativeResize(m0 + nb);
    m.lower.tail(nb).setConstant(-1e6);  // unbounded in effect (the bounds must be finite)
  }
  if (base.upper.size() > 0) {
    m.upper.conservativeResize(m0 + nb);
    m.upper.tail(nb).setConstant(1e6);
  }
  return m;
}

Result<ModelFit> FitLinearModel(const LinearShapeModel& model, const Template& tmpl, const SurfaceIndex& scan,
                                const Similarity& initial, const Eigen::MatrixXd& lms, const Eigen::VectorXd& lw,
                                const ModelFitOptions& o, const Eigen::MatrixXd* gate,
                                const std::vector<char>* observed) {
  FR_RETURN_IF_ERROR(o.Check());
  const int n = tmpl.num_vertices();
  const int m = model.num_modes();
  const bool gated = gate != nullptr && o.gate_mm > 0;
  if (gated && (gate->rows() != n || gate->cols() != 3))
    return MakeError(ErrorCode::kInvalidArgument, "model fit: the gate is not #n by 3");
  if (observed && static_cast<int>(observed->size()) != n)
    return MakeError(ErrorCode::kInvalidArgument, "model fit: the observed mask is not #n");
  if (model.mean.rows() != n || model.basis.rows() != 3 * n || model.prior_mean.size() != m ||
      model.prior_sigma.size() != m || (m > 0 && !(model.prior_sigma.minCoeff() > 0))) {
    return MakeError(ErrorCode::kInvalidArgument, "model fit: inconsistent shape model");
  }
  const bool bounded = model.lower.size() > 0 || model.upper.size() > 0;
  if (bounded && (model.lower.size() != m || model.upper.size() != m || !(model.upper - model.lower).allFinite() ||
                  (model.upper - model.lower).minCoeff() < 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "model fit: inconsistent coefficient bounds");
  }
  const Eigen::MatrixXd& B = model.basis;
  const Eigen::MatrixXd& T = model.mean;
  // Unknowns: [c_dense (md), c_sparse (ms), omega, tau]. The dense data rows carry c_dense and the
  // pose (columns 0..md-1 and md..md+5 of Ad); the local modes' rows are sparse (As).
  const int md = model.num_dense(), ms = m - md;
  if (model.sparse.cols() > 0 && model.sparse.rows() != 3 * n)
    return MakeError(ErrorCode::kInvalidArgument, "model fit: inconsistent local modes");
  const Eigen::SparseMatrix<double, Eigen::RowMajor> Sr = model.sparse;  // row 3i + r: vertex i's coordinate r
  // Per data vertex, the local modes it lies in and their 3-vectors (the union of its three rows'
  // columns), laid out as the data rows' sparse pattern: row k of As has entries [start[k], start[k+1]).
  std::vector<int> as_start(1, 0), as_col;
  std::vector<Eigen::Vector3d> as_vec;
  std::vector<int> face;  // the vertices that give data
  {
    const double margin = o.head_neck_weight > 0 ? o.head_neck_margin_mm : -1;
    for (int i = 0; i < n; ++i) {
      if ((tmpl.InFace(i) || tmpl.face_distance_mm[i] <= margin) && (!observed || (*observed)[i])) face.push_back(i);
    }
  }
  if (ms > 0) {
    std::vector<Eigen::Vector3d> acc(ms, Eigen::Vector3d::Zero());
    std::vector<char> seen(ms, 0);
    std::vector<int> cols;
    for (int i : face) {
      cols.clear();
      for (int r = 0; r < 3; ++r)
        for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator e(Sr, 3 * i + r); e; ++e) {
          const int j = static_cast<int>(e.col());
          if (!seen[j]) {
            seen[j] = 1;
            cols.push_back(j);
          }
          acc[j][r] = e.value();
        }
      std::sort(cols.begin(), cols.end());
      for (int j : cols) {
        as_col.push_back(j);
        as_vec.push_back(acc[j]);
        acc[j].setZero();
        seen[j] = 0;
      }
      as_start.push_back(static_cast<int>(as_col.size()));
    }
  }
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180);
  const double inv_d2 = 1.0 / (o.data_sigma_mm * o.data_sigma_mm);
  const double inv_l2 = 1.0 / (o.landmark_sigma_mm * o.landmark_sigma_mm);
  ModelFit fit;
  fit.coefficients = model.prior_mean;
  if (bounded) fit.coefficients = fit.coefficients.cwiseMax(model.lower).cwiseMin(model.upper);
  fit.pose = initial;
  fit.pose.scale = 1;  // the modes carry head size
  Eigen::MatrixXd S = model.Shape(fit.coefficients);  // current shape, model frame
  Eigen::MatrixXd Ad(face.size(), md + 6);            // the weighted data rows of one iteration (below)
  Eigen::VectorXd bd(face.size()), rd(face.size());   // their right-hand sides, and the raw residuals
  std::vector<Eigen::Vector3d> ws(face.size(), Eigen::Vector3d::Zero());  // weighted template-frame normals
  std::vector<int> closest_triangle(face.size(), -1);  // the last iteration's: where the next one's search starts
  for (int it = 0; it < o.iterations; ++it) {
    Eigen::MatrixXd X = fit.pose.Apply(S);
    Eigen::MatrixXd N = VertexNormals(X, tmpl.mesh.F);
    std::vector<SurfacePoint> hit(face.size());
    ParallelFor(static_cast<int>(face.size()), [&](int k) {
      SurfacePoint p = scan.Closest(X.row(face[k]).transpose(), o.max_distance_mm, closest_triangle[k]);
      closest_triangle[k] = p.found ? p.triangle : -1;
      if (!p.found || p.on_boundary || N.row(face[k]).dot(p.normal) < cos_max) return;
      if (gated && (p.point - gate->row(face[k]).transpose()).norm() > o.gate_mm) return;
      hit[k] = p;
    });
    // One Gauss-Newton step in (c, omega, tau): X_i(c) as above, then a small rotation omega about the
    // centroid and a translation tau: X_i' = X_i(c) + omega x (Xbar_i - centroid) + tau.
    const double s = fit.pose.scale;
    const Eigen::Matrix3d& R = fit.pose.R;
    const Eigen::Vector3d cen = X.colwise().mean().transpose();
    const int u = m + 6;
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(u, u);
    H.bottomRightCorner(6, 6) = 1e-6 * Eigen::MatrixXd::Identity(6, 6);  // keeps the pose block definite
    Eigen::VectorXd g = Eigen::VectorXd::Zero(u);
    for (int k = 0; k < m; ++k) {
      double p = 1.0 / (model.prior_sigma[k] * model.prior_sigma[k]);
      H(k, k) += p;
      g[k] += p * model.prior_mean[k];
    }
    // Least squares first (the start may be millimetres off), then the robust weights.
    const bool robust = o.robust_scale_mm > 0 && it >= o.iterations / 2;
    // The data rows, each scaled by the square root of its weight (row k for face vertex k, zero
    // without a correspondence): H += A^T A and g += A^T b as blocked matrix products (Eigen) instead of a
    // rank-1 update per vertex, in two fixed halves side by side and summed in order (the same result
    // on any thread count).
    ParallelFor(static_cast<int>(face.size()), [&](int k) {
      if (!hit[k].found) {
        Ad.row(k).setZero();
        bd[k] = 0;
        rd[k] = 0;
        return;
      }
      const int i = face[k];
      const Eigen::Vector3d& nm = hit[k].normal;
      Eigen::Vector3d xbar = X.row(i).transpose();
      Eigen::Vector3d mt = s * (R.transpose() * nm);  // normal pulled into the template frame
      Ad.row(k).head(md) = mt.transpose() * B.middleRows(3 * i, 3);
      Ad.row(k).segment<3>(md) = (xbar - cen).cross(nm).transpose();
      Ad.row(k).tail<3>() = nm.transpose();
      double b = nm.dot(hit[k].point - fit.pose.t) - mt.dot(T.row(i).transpose());
      double r = nm.dot(xbar - hit[k].point);
      const double wi = tmpl.InFace(i) ? inv_d2 : o.head_neck_weight * inv_d2;
      const double wr = robust ? wi / (1 + (r / o.robust_scale_mm) * (r / o.robust_scale_mm)) : wi;
      const double sw = std::sqrt(wr);
      Ad.row(k) *= sw;
      bd[k] = sw * b;
      rd[k] = r;
      ws[k] = mt * sw;
    });
    // The local modes' data rows (As): row k = ws_k . (rows 3i..3i+2 of the sparse basis).
    std::vector<double> as_val(as_col.size(), 0.0);
    if (ms > 0) {
      ParallelFor(static_cast<int>(face.size()), [&](int k) {
        for (int e = as_start[k]; e < as_start[k + 1]; ++e) as_val[e] = hit[k].found ? ws[k].dot(as_vec[e]) : 0.0;
      });
    }
    double sq = 0;
    int used = 0;
    for (size_t k = 0; k < face.size(); ++k) {
      if (!hit[k].found) continue;
      sq += rd[k] * rd[k];
      ++used;
    }
    const int rows = static_cast<int>(face.size()), half = rows / 2;
    const int ud = md + 6;
    Eigen::MatrixXd Hpart[2] = {Eigen::MatrixXd::Zero(ud, ud), Eigen::MatrixXd::Zero(ud, ud)};
    Eigen::VectorXd gpart[2];
    ParallelFor(2, [&](int p) {
      const int from = p == 0 ? 0 : half, count = p == 0 ? half : rows - half;
      Hpart[p].selfadjointView<Eigen::Lower>().rankUpdate(Ad.middleRows(from, count).transpose());
      gpart[p] = Ad.middleRows(from, count).transpose() * bd.segment(from, count);
    });
    const Eigen::MatrixXd Hdd = Eigen::MatrixXd(Hpart[0].selfadjointView<Eigen::Lower>()) +
                                Eigen::MatrixXd(Hpart[1].selfadjointView<Eigen::Lower>());
    const Eigen::VectorXd gd = gpart[0] + gpart[1];
    // Scatter [c_dense, pose] into the unknowns' order; the local modes' blocks from As.
    H.topLeftCorner(md, md) += Hdd.topLeftCorner(md, md);
    H.bottomRightCorner(6, 6) += Hdd.bottomRightCorner(6, 6);
    H.block(0, m, md, 6) += Hdd.block(0, md, md, 6);
    H.block(m, 0, 6, md) += Hdd.block(md, 0, 6, md);
    g.head(md) += gd.head(md);
    g.tail(6) += gd.tail(6);
    if (ms > 0) {
      // As^T As, As^T Ad and As^T b row by row (each row has a few dozen entries), in two fixed halves.
      Eigen::MatrixXd Hss[2] = {Eigen::MatrixXd::Zero(ms, ms), Eigen::MatrixXd::Zero(ms, ms)};
      Eigen::MatrixXd Hsdp[2] = {Eigen::MatrixXd::Zero(ms, ud), Eigen::MatrixXd::Zero(ms, ud)};
      Eigen::VectorXd gsp[2] = {Eigen::VectorXd::Zero(ms), Eigen::VectorXd::Zero(ms)};
      ParallelFor(2, [&](int p) {
        const int from = p == 0 ? 0 : half, to = p == 0 ? half : rows;
        for (int k = from; k < to; ++k) {
          if (!hit[k].found) continue;
          for (int a = as_start[k]; a < as_start[k + 1]; ++a) {
            const double va = as_val[a];
            Hsdp[p].row(as_col[a]) += va * Ad.row(k);
            gsp[p][as_col[a]] += va * bd[k];
            for (int b = as_start[k]; b < as_start[k + 1]; ++b) Hss[p](as_col[a], as_col[b]) += va * as_val[b];
          }
        }
      });
      const Eigen::MatrixXd Hsd = Hsdp[0] + Hsdp[1];  // ms by ud
      H.block(md, md, ms, ms) += Hss[0] + Hss[1];
      H.block(md, 0, ms, md) += Hsd.leftCols(md);
      H.block(0, md, md, ms) += Hsd.leftCols(md).transpose();
      H.block(md, m, ms, 6) += Hsd.rightCols(6);
      H.block(m, md, 6, ms) += Hsd.rightCols(6).transpose();
      g.segment(md, ms) += gsp[0] + gsp[1];
    }
    if (used < 100) return MakeError(ErrorCode::kFailedPrecondition, "model fit: the scan does not overlap the face");
    for (int l = 0; l < lms.rows(); ++l) {
      if (!(lw.size() == lms.rows() && lw[l] > 0) || !lms.row(l).allFinite()) continue;
      const int i = tmpl.landmarks[l];
      Eigen::Vector3d xbar = X.row(i).transpose();
      // s R (T_i + B_i c) + t + omega x (xbar - cen) + tau = p
      Eigen::MatrixXd A(3, u);
      A.leftCols(md) = s * R * B.middleRows(3 * i, 3);
      if (ms > 0) {
        Eigen::MatrixXd Bs = Eigen::MatrixXd::Zero(3, ms);
        for (int r = 0; r < 3; ++r)
          for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator e(Sr, 3 * i + r); e; ++e)
            Bs(r, e.col()) = e.value();
        A.middleCols(md, ms) = s * R * Bs;
      }
      Eigen::Vector3d d = xbar - cen;
      Eigen::Matrix3d cross;  // omega x d = -[d]x omega
      cross << 0, d.z(), -d.y(), -d.z(), 0, d.x(), d.y(), -d.x(), 0;
      A.middleCols(m, 3) = cross;
      A.rightCols(3).setIdentity();
      Eigen::Vector3d b = lms.row(l).transpose() - fit.pose.t - s * R * T.row(i).transpose();
      H.noalias() += lw[l] * inv_l2 * A.transpose() * A;
      g.noalias() += lw[l] * inv_l2 * A.transpose() * b;
    }
    // A held pose drops (omega, tau) from the system.
    const int k = o.fit_pose ? u : m;
    Eigen::VectorXd sol = Eigen::VectorXd::Zero(u);
    if (bounded) {
      sol.head(k) = SolveBoxed(H.topLeftCorner(k, k), g.head(k), model.lower, model.upper);
    } else {
      sol.head(k) = H.topLeftCorner(k, k).ldlt().solve(g.head(k));
    }
    fit.coefficients = sol.head(m);
    Eigen::Vector3d omega = sol.segment<3>(m), tau = sol.tail<3>();
    Eigen::Matrix3d dR = omega.norm() > 0 ? Eigen::AngleAxisd(omega.norm(), omega.normalized()).toRotationMatrix()
                                          : Eigen::Matrix3d::Identity();
    // X' = dR (X - cen) + cen + tau  =>  R' = dR R,  t' = dR (t - cen) + cen + tau.
    fit.pose.R = dR * R;
    fit.pose.t = dR * (fit.pose.t - cen) + cen + tau;
    S = model.Shape(fit.coefficients);
    fit.rms_mm = std::sqrt(sq / used);
  }
  fit.V = fit.pose.Apply(S);
  return fit;
}

}  // namespace facerig::recon
