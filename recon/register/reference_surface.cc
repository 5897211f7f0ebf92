#include "recon/register/reference_surface.h"

#include <fmt/format.h>

#include "recon/geom/subdivide.h"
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
  return fit.Check();
}

namespace {
// P applied to the mean and to every mode (each mode a #n by 3 field).
LinearShapeModel OnLoopSurface(const LinearShapeModel& m, const Eigen::SparseMatrix<double>& P) {
  LinearShapeModel o = m;
  const int n = static_cast<int>(m.mean.rows());
  o.mean = P * m.mean;
  Eigen::MatrixXd d(n, 3);
  for (int k = 0; k < m.num_modes(); ++k) {
    for (int i = 0; i < n; ++i) d.row(i) = m.basis.block<3, 1>(3 * i, k).transpose();
    const Eigen::MatrixXd e = P * d;
    for (int i = 0; i < n; ++i) o.basis.block<3, 1>(3 * i, k) = e.row(i).transpose();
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
  if (neutral) {
    x.prior_mean.head(m) = neutral->identity;
    x.prior_sigma.head(m).setConstant(o.identity_sigma);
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
  const LinearShapeModel surface =
      OnLoopSurface(*control, LoopVertexOperator(tmpl.mesh.F, n, o.levels));
  // Start: the prior shape similarity-fitted to the TU mesh's face region.
  Eigen::VectorXd w(n);
  for (int i = 0; i < n; ++i) w[i] = tmpl.InFace(i) ? 1.0 : 0.0;
  const Similarity start = FitSimilarity(surface.Shape(surface.prior_mean), tu.V, w, true);
  auto fit =
      FitLinearModel(surface, tmpl, scan, start, Eigen::MatrixXd::Constant(68, 3, std::nan("")),
                     Eigen::VectorXd::Zero(68), o.fit);
  if (!fit.ok()) return fit.error().WithContext("reference surface");
  ReferenceSurface r;
  r.levels = o.levels;
  r.control = tu;
  r.control.V = fit->pose.Apply(control->Shape(fit->coefficients));
  const int m = std::min<int>(o.identity_modes, tmpl.num_identities());
  r.identity = fit->coefficients.head(m);
  if (weights) r.expression = fit->coefficients.tail(fit->coefficients.size() - m);
  r.rms_mm = fit->rms_mm;
  return r;
}

}  // namespace facerig::recon
