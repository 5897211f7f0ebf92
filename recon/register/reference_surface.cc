#include "recon/register/reference_surface.h"

#include <fmt/format.h>

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <cmath>
#include <numbers>

#include "common/base/parallel.h"
#include "recon/geom/subdivide.h"
#include "recon/geom/topology.h"
#include "recon/register/similarity.h"

namespace facerig::recon {

Status ReferenceOptions::Check() const {
  if (levels < 0 || levels > 4)
    return MakeError(ErrorCode::kInvalidArgument, "reference: levels must be in 0..4");
  if (identity_modes < 0)
    return MakeError(ErrorCode::kInvalidArgument, "reference: identity_modes must be >= 0");
  if (!(identity_sigma > 0) || !(expression_sigma > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "reference: prior sigmas must be > 0");
  }
  if (!(follow_scale_mm >= 0)) return MakeError(ErrorCode::kInvalidArgument, "reference: follow_scale_mm must be >= 0");
  if (!(tu_gate_mm >= 0)) return MakeError(ErrorCode::kInvalidArgument, "reference: tu_gate_mm must be >= 0");
  if (follow_iterations < 1 || follow_iterations > 20)
    return MakeError(ErrorCode::kInvalidArgument, "reference: follow_iterations must be in 1..20");
  if (!(max_distance_mm > 0)) return MakeError(ErrorCode::kInvalidArgument, "reference: max_distance_mm must be > 0");
  if (!(field_rms_mm >= 0) || !(field_support_mm > 0) || !(field_spacing_mm > 0) || field_iterations < 1)
    return MakeError(ErrorCode::kInvalidArgument,
                     "reference: field_rms_mm must be >= 0, field_support_mm and field_spacing_mm > 0, "
                     "field_iterations >= 1");
  return fit.Check();
}

namespace {
// P applied to the mean and to every mode (each mode a #n by 3 field).
LinearShapeModel OnLoopSurface(const LinearShapeModel& m, const Eigen::SparseMatrix<double>& P) {
  LinearShapeModel o = m;
  const int n = static_cast<int>(m.mean.rows());
  o.mean = P * m.mean;
  Eigen::MatrixXd d(n, 3);
  for (int k = 0; k < m.num_dense(); ++k) {
    for (int i = 0; i < n; ++i) d.row(i) = m.basis.block<3, 1>(3 * i, k).transpose();
    const Eigen::MatrixXd e = P * d;
    for (int i = 0; i < n; ++i) o.basis.block<3, 1>(3 * i, k) = e.row(i).transpose();
  }
  if (m.sparse.cols() > 0) {
    // The local modes' rows are (x0, y0, z0, x1, ...): P acts on each coordinate, P (x) I_3.
    std::vector<Eigen::Triplet<double>> t;
    t.reserve(3 * P.nonZeros());
    for (int k = 0; k < P.outerSize(); ++k) {
      for (Eigen::SparseMatrix<double>::InnerIterator it(P, k); it; ++it) {
        for (int c = 0; c < 3; ++c)
          t.emplace_back(3 * static_cast<int>(it.row()) + c, 3 * static_cast<int>(it.col()) + c, it.value());
      }
    }
    Eigen::SparseMatrix<double> P3(3 * n, 3 * n);
    P3.setFromTriplets(t.begin(), t.end());
    o.sparse = (P3 * m.sparse).pruned();
  }
  return o;
}

// The control-space model: identity modes, plus blendshapes for an expression.
Result<LinearShapeModel> ControlModel(const Template& tmpl,
                                      const std::map<std::string, double>* weights,
                                      const ReferenceSurface* neutral, const ReferenceOptions& o) {
  LinearShapeModel id = IdentityModel(tmpl, o.identity_modes);
  if (!weights) return id;
  const int n = tmpl.num_vertices(), m = id.num_modes();
  const auto& names = tmpl.model->expression_names;
  const int e = static_cast<int>(names.size());
  for (const auto& [name, w] : *weights) {
    if (!tmpl.model->expression.count(name)) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("reference: unknown blendshape '{}'", name));
    }
  }
  LinearShapeModel x;
  x.mean = id.mean;
  x.basis.resize(3 * n, m + e);
  x.basis.leftCols(m) = id.basis;
  x.prior_mean = Eigen::VectorXd::Zero(m + e);
  x.prior_sigma = Eigen::VectorXd::Ones(m + e);
  if (neutral && neutral->identity.size() != m) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("reference: the neutral reference has {} identity coefficients, the model {}",
                    neutral->identity.size(), m));
  }
  if (neutral && neutral->departure_mm.size() > 0 && neutral->departure_mm.size() != n) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("reference: the neutral reference's departure_mm has {} values, the template {} vertices",
                    neutral->departure_mm.size(), n));
  }
  if (neutral) {
    x.prior_mean.head(m) = neutral->identity;
    x.prior_sigma.head(m).setConstant(o.identity_sigma);
    if (o.expression_over_neutral && neutral->departure_mm.size() == n) {
      // Over the neutral's own surface (header): the modes' shape with the neutral's departure along
      // its normals; the identity modes then model departures from it.
      x.mean = id.Shape(neutral->identity);
      const Eigen::MatrixXd N = VertexNormals(x.mean, tmpl.mesh.F);
      for (int i = 0; i < n; ++i) x.mean.row(i) += neutral->departure_mm[i] * N.row(i);
      x.prior_mean.head(m).setZero();
    }
  }
  for (int b = 0; b < e; ++b) {
    FR_ASSIGN_OR_RETURN(auto posed, tmpl.Posed({{names[b], 1.0}}));
    const Eigen::MatrixXd d = posed - tmpl.mesh.V;
    for (int i = 0; i < n; ++i) x.basis.block<3, 1>(3 * i, m + b) = d.row(i).transpose();
    auto it = weights->find(names[b]);
    x.prior_mean[m + b] = it == weights->end() ? 0.0 : it->second;
    x.prior_sigma[m + b] = o.expression_sigma;
  }
  return x;
}

// The follow stage (header): moves `C` (#n by 3, control mesh in the scan frame) along its normals
// by the smooth field that puts its Loop surface on the scan. Returns the field (`offsets`, #n mm) and
// the final point-to-plane rms of the used samples. `tu`: the TU mesh (scan frame), for the gate.
Status FollowScan(const Template& tmpl, const SurfaceIndex& scan, const Eigen::MatrixXd& tu, const ReferenceOptions& o,
                  Eigen::MatrixXd* C, Eigen::VectorXd* offsets, double* fit_rms) {
  const Eigen::MatrixXi& F0 = tmpl.mesh.F;
  const int n = static_cast<int>(C->rows());
  // S: the Loop steps as one sparse map, and the finest level's triangles.
  Eigen::SparseMatrix<double> S(n, n);
  S.setIdentity();
  Eigen::MatrixXi Fl = F0;
  int nl = n;
  for (int l = 0; l < o.levels; ++l) {
    Eigen::SparseMatrix<double> step = LoopStepMatrix(Fl, nl);
    S = (step * S).pruned();
    Mesh next = SubdivideLoop(Mesh{Eigen::MatrixXd::Zero(nl, 3), Fl, {}, {}}, 1);
    Fl = next.F;
    nl = static_cast<int>(next.V.rows());
  }
  if (S.rows() != nl) return MakeError(ErrorCode::kInternal, "reference: Loop step matrix and subdivision disagree");
  const Eigen::MatrixXd gate = S * tu;  // the TU mesh's own samples (header, "Gate")
  const Eigen::MatrixXd Nc = VertexNormals(*C, F0);
  // The umbrella Laplacian and the mean edge of the control mesh.
  std::vector<std::vector<int>> ring(n);
  double edge_sum = 0;
  int edges = 0;
  for (int f = 0; f < F0.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int a = F0(f, k), b = F0(f, (k + 1) % 3);
      ring[a].push_back(b);
      ring[b].push_back(a);
      if (tmpl.InFace(a) && tmpl.InFace(b)) {
        edge_sum += (C->row(a) - C->row(b)).norm();
        ++edges;
      }
    }
  }
  std::vector<Eigen::Triplet<double>> lt;
  for (int v = 0; v < n; ++v) {
    std::sort(ring[v].begin(), ring[v].end());
    ring[v].erase(std::unique(ring[v].begin(), ring[v].end()), ring[v].end());
    lt.emplace_back(v, v, 1.0);
    for (int u : ring[v]) lt.emplace_back(v, u, -1.0 / static_cast<double>(ring[v].size()));
  }
  Eigen::SparseMatrix<double> L(n, n);
  L.setFromTriplets(lt.begin(), lt.end());
  const double h = edges > 0 ? edge_sum / edges : 1.0;
  const double rho = std::pow(4.0, o.levels);
  const double lambda = 16.0 * rho * std::pow(o.follow_scale_mm / (2 * std::numbers::pi * h), 4);
  const Eigen::SparseMatrix<double> R = lambda * (L.transpose() * L);
  Eigen::SparseMatrix<double> Eye(n, n);
  Eye.setIdentity();
  Eigen::VectorXd delta = Eigen::VectorXd::Zero(n);
  const Eigen::SparseMatrix<double, Eigen::RowMajor> Sr = S;  // row k: fine vertex k's control weights
  double last_rms = 0;
  for (int it = 0; it <= o.follow_iterations; ++it) {  // the last round only measures
    Eigen::MatrixXd Cd = *C;
    for (int v = 0; v < n; ++v) Cd.row(v) += delta[v] * Nc.row(v);
    const Eigen::MatrixXd Y = S * Cd;
    const Eigen::MatrixXd NY = VertexNormals(Y, Fl);
    // IRLS: the Cauchy scale falls from a millimetre to the model fit's robust scale.
    const double t = o.follow_iterations > 1 ? std::min(1.0, static_cast<double>(it) / (o.follow_iterations - 1)) : 1.0;
    const double scale = std::exp(t * std::log(std::max(o.fit.robust_scale_mm, 1e-3)));
    std::vector<double> res(nl, 0), wt(nl, 0);
    ParallelFor(nl, [&](int k) {
      SurfacePoint p = scan.Closest(Y.row(k).transpose(), o.max_distance_mm);
      if (!p.found || p.on_boundary) return;
      const Eigen::Vector3d m = NY.row(k).transpose();
      if (m.dot(p.normal) < 0.5) return;  // another layer (lips, lids)
      if (o.tu_gate_mm > 0 && (p.point - gate.row(k).transpose()).norm() > o.tu_gate_mm) return;
      const double r = m.dot(Y.row(k).transpose() - p.point);
      res[k] = r;
      wt[k] = 1.0 / (1.0 + (r / scale) * (r / scale));
    });
    std::vector<Eigen::Triplet<double>> jt;
    double ss = 0;
    int used = 0;
    for (int k = 0; k < nl; ++k) {
      if (wt[k] <= 0) continue;
      ss += res[k] * res[k];
      ++used;
      const Eigen::Vector3d m = NY.row(k).transpose();
      for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator e(Sr, k); e; ++e) {
        jt.emplace_back(k, static_cast<int>(e.col()), e.value() * m.dot(Nc.row(e.col()).transpose()));
      }
    }
    if (used == 0) return MakeError(ErrorCode::kFailedPrecondition, "reference: the surface is nowhere near the scan");
    last_rms = std::sqrt(ss / used);
    if (it == o.follow_iterations) break;
    Eigen::SparseMatrix<double> J(nl, n);
    J.setFromTriplets(jt.begin(), jt.end());
    const Eigen::Map<const Eigen::VectorXd> W(wt.data(), nl), r(res.data(), nl);
    // Linearised in the step: residual(delta + s) ~ r + J s.
    const Eigen::SparseMatrix<double> JtW = J.transpose() * W.asDiagonal();
    const Eigen::SparseMatrix<double> A = JtW * J + R + 1e-6 * rho * Eye;
    const Eigen::VectorXd b = -(JtW * r) - R * delta - 1e-6 * rho * delta;
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(A);
    if (solver.info() != Eigen::Success)
      return MakeError(ErrorCode::kInternal, "reference: the follow stage's system is singular");
    delta += solver.solve(b);
  }
  for (int v = 0; v < n; ++v) C->row(v) += delta[v] * Nc.row(v);
  *offsets = delta;
  *fit_rms = last_rms;
  return OkStatus();
}
}  // namespace

Result<ReferenceSurface> FitReferenceSurface(const Template& tmpl, const SurfaceIndex& scan,
                                             const Mesh& tu,
                                             const std::map<std::string, double>* weights,
                                             const ReferenceSurface* neutral,
                                             const ReferenceOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  const int n = tmpl.num_vertices();
  if (tu.V.rows() != n)
    return MakeError(ErrorCode::kInvalidArgument,
                     "reference: the TU mesh is not in the template's topology");
  auto control = ControlModel(tmpl, weights, neutral, o);
  if (!control.ok()) return control.error();
  const Eigen::SparseMatrix<double> P = LoopVertexOperator(tmpl.mesh.F, n, o.levels);
  const LinearShapeModel surface = OnLoopSurface(*control, P);
  // Start: the prior shape similarity-fitted to the TU mesh's face region.
  Eigen::VectorXd w(n);
  for (int i = 0; i < n; ++i) w[i] = tmpl.InFace(i) ? 1.0 : 0.0;
  const Similarity start = FitSimilarity(surface.Shape(surface.prior_mean), tu.V, w, true);
  const Eigen::MatrixXd no_landmarks = Eigen::MatrixXd::Constant(68, 3, std::nan(""));
  // The gate (header): the TU mesh's own limit points.
  const Eigen::MatrixXd gate = P * tu.V;
  ModelFitOptions fo = o.fit;
  fo.gate_mm = o.tu_gate_mm;
  auto fit = FitLinearModel(surface, tmpl, scan, start, no_landmarks, Eigen::VectorXd::Zero(68), fo, &gate);
  if (!fit.ok()) return fit.error().WithContext("reference surface");
  const int m = std::min<int>(o.identity_modes, tmpl.num_identities());
  // What an expression's prior centres on (ControlModel): the modes' own fit.
  const Eigen::VectorXd modes_identity = fit->coefficients.head(m);
  const Similarity modes_pose = fit->pose;
  const Eigen::MatrixXd modes_shape = control->Shape(fit->coefficients);  // template frame
  const LinearShapeModel* shape = &*control;
  LinearShapeModel control_field;
  if (!weights && o.field_rms_mm > 0) {
    // Then the modes with the normal field, from the modes' pose (header).
    control_field = WithLocalModes(*control, NormalField(tmpl, o.field_support_mm, o.field_spacing_mm, o.field_rms_mm));
    const LinearShapeModel surface_field = OnLoopSurface(control_field, P);
    ModelFitOptions mf = fo;
    mf.iterations = o.field_iterations;
    auto with_field =
        FitLinearModel(surface_field, tmpl, scan, fit->pose, no_landmarks, Eigen::VectorXd::Zero(68), mf, &gate);
    if (!with_field.ok()) return with_field.error().WithContext("reference surface (normal field)");
    fit = std::move(with_field);
    shape = &control_field;
  }
  ReferenceSurface r;
  r.levels = o.levels;
  r.control = tu;
  r.control.V = fit->pose.Apply(shape->Shape(fit->coefficients));
  r.identity = modes_identity;
  if (weights) r.expression = fit->coefficients.segment(m, control->num_dense() - m);
  r.rms_mm = fit->rms_mm;
  r.model_rms_mm = fit->rms_mm;
  if (!weights && o.follow_scale_mm > 0) {
    double fit_rms = 0;
    Status s = FollowScan(tmpl, scan, tu.V, o, &r.control.V, &r.offsets, &fit_rms);
    if (!s.ok()) return s.error().WithContext("reference surface (--reference-follow-mm 0 skips its follow stage)");
    r.rms_mm = fit_rms;
  }
  if (!weights) {
    // The surface's departure from the modes' fit along the modes' normals, template frame (header).
    const Eigen::MatrixXd A = modes_pose.Apply(modes_shape);
    const Eigen::MatrixXd NA = VertexNormals(A, tmpl.mesh.F);
    r.departure_mm.resize(n);
    for (int v = 0; v < n; ++v) r.departure_mm[v] = (r.control.V.row(v) - A.row(v)).dot(NA.row(v)) / modes_pose.scale;
  }
  if (r.offsets.size() == n) {
    double fs = 0;
    int fc = 0;
    for (int v = 0; v < n; ++v) {
      if (!tmpl.InFace(v)) continue;
      fs += r.offsets[v] * r.offsets[v];
      ++fc;
    }
    r.follow_rms_mm = fc ? std::sqrt(fs / fc) : 0.0;
  }
  return r;
}

}  // namespace facerig::recon
