#include "recon/register/register.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "common/base/log.h"
#include "common/base/parallel.h"
#include "common/base/time.h"
#include "recon/geom/topology.h"

namespace facerig::recon {

Status RegisterOptions::Check() const {
  FR_RETURN_IF_ERROR(nicp.Check());
  if (rigid_iterations < 0 || rigid_stride < 1 || !(rigid_max_distance_mm > 0) || face_weight < 0 ||
      head_neck_weight < 0 || contour_landmark_weight < 0 || !(landmark_outlier_mm > 0) ||
      !(expression_tangent_anchor >= 0) || !(detected_landmark_scale_mm >= 0) || !(model_field_rms_mm >= 0) ||
      model_field_iterations < 1 || !(expression_field_rms_mm >= 0) || !(model_field_support_mm > 0) ||
      !(model_field_spacing_mm > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "register: options out of range");
  }
  return observe.Check();
}

const char* ExpressionBasisName(ExpressionBasis b) {
  switch (b) {
    case ExpressionBasis::kTransfer:
      return "transfer";
    case ExpressionBasis::kAdditive:
      return "additive";
    case ExpressionBasis::kBest:
      return "best";
  }
  return "?";
}

const char* LandmarkSourceName(LandmarkSource s) {
  switch (s) {
    case LandmarkSource::kDetected:
      return "detected";
    case LandmarkSource::kAnnotated:
      return "annotated";
  }
  return "?";
}

double ScanMisfit(const Template& tmpl, const SurfaceIndex& scan, const Eigen::MatrixXd& V, double cutoff_mm) {
  double sq = 0;
  int n = 0;
  for (int i = 0; i < tmpl.num_vertices(); ++i) {
    if (!tmpl.InFace(i)) continue;
    const SurfacePoint p = scan.Closest(V.row(i).transpose(), cutoff_mm);
    const double d = p.found ? std::min(p.distance, cutoff_mm) : cutoff_mm;
    sq += d * d;
    ++n;
  }
  return n ? std::sqrt(sq / n) : 0;
}

namespace {
// Landmarks that do not move with expression: eye corners (36, 39, 42, 45), nose bridge and tip (27..30).
bool Stable(int l) { return l == 36 || l == 39 || l == 42 || l == 45 || (l >= 27 && l <= 30); }
}  // namespace

Result<Registration> RegisterScan(const Template& tmpl, const SurfaceIndex& scan, const Eigen::MatrixXd& lms,
                                  const RegisterOptions& o, const ExpressionStart* expr,
                                  const std::function<void(const std::string&)>& progress) {
  return RegisterScan(tmpl, scan, lms, Eigen::VectorXd(), o, expr, progress);
}

Result<Registration> RegisterScan(const Template& tmpl, const SurfaceIndex& scan, const Eigen::MatrixXd& lms,
                                  const Eigen::VectorXd& confidence, const RegisterOptions& o,
                                  const ExpressionStart* expr,
                                  const std::function<void(const std::string&)>& progress) {
  FR_RETURN_IF_ERROR(o.Check());
  if (confidence.size() != 0 && (confidence.size() != lms.rows() || !confidence.allFinite() ||
                                 confidence.minCoeff() < 0 || confidence.maxCoeff() > 1)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("register: landmark confidence must be {} values in [0, 1]", lms.rows()));
  }
  // Each landmark's own weight: the contour's trust times its confidence.
  auto own_weight = [&](int l) {
    return (l <= 16 ? o.contour_landmark_weight : 1.0) * (confidence.size() ? confidence[l] : 1.0);
  };
  const int n = tmpl.num_vertices();
  const bool expression = expr != nullptr;
  if (expression && expr->shape.rows() != n) return MakeError(ErrorCode::kInvalidArgument, "register: start shape size");
  if (lms.rows() != static_cast<int>(tmpl.landmarks.size()) || lms.cols() != 3) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("register: expected {} scan landmarks, got {}", tmpl.landmarks.size(), lms.rows()));
  }
  auto say = [&](const std::string& m) {
    Logger("recon.register")->info("{}", m);
    if (progress) progress(m);
  };
  const Eigen::MatrixXd& V0 = expression ? expr->shape : tmpl.mesh.V;
  Stopwatch stage;
  auto lap = [&stage](double* to) {
    *to = stage.s();
    stage = Stopwatch{};
  };

  // 1. Landmark Procrustes (present landmarks only; stable ones for expressions).
  Eigen::MatrixXd src = tmpl.LandmarkPositions(V0);
  Eigen::VectorXd w(lms.rows());
  int present = 0;
  for (int l = 0; l < lms.rows(); ++l) {
    bool ok = lms.row(l).allFinite() && (!expression || Stable(l)) && own_weight(l) > 0;
    w[l] = ok ? own_weight(l) : 0.0;
    present += ok;
  }
  if (present < 4) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("register: only {} usable landmarks (need at least 4)", present));
  }
  Eigen::MatrixXd dst = lms;
  for (int l = 0; l < dst.rows(); ++l) {
    if (!dst.row(l).allFinite()) dst.row(l) = src.row(l);  // weight 0 anyway
  }
  Registration r;
  r.landmark_source = o.landmark_source;
  r.landmark_scan_distance_mm.assign(lms.rows(), -1);
  r.landmark_confidence.assign(lms.rows(), 1.0);
  for (int l = 0; l < confidence.size(); ++l) r.landmark_confidence[l] = confidence[l];
  for (int l = 0; l < lms.rows(); ++l) {
    if (!lms.row(l).allFinite()) continue;
    const SurfacePoint p = scan.Closest(lms.row(l).transpose(), 50);
    if (p.found) r.landmark_scan_distance_mm[l] = p.distance;
  }
  if (expression) {
    r.initial = FitSimilarity(src, dst, w, /*with_scale=*/false);
    r.landmark_used.assign(lms.rows(), 0);
    r.landmark_ignored.assign(lms.rows(), 0);
    for (int l = 0; l < lms.rows(); ++l) {
      const bool given = lms.row(l).allFinite();
      r.landmark_used[l] = given && (o.expression_mobile_landmarks || Stable(l)) && own_weight(l) > 0;  // guide NICP
      r.landmark_ignored[l] = given && !r.landmark_used[l];
    }
  } else {
    r.initial = FitSimilarityRobust(src, dst, w, o.landmark_outlier_mm, &r.landmark_used);
    for (int l = 0; l < lms.rows(); ++l) r.landmark_used[l] = r.landmark_used[l] && w[l] > 0;
  }
  Eigen::MatrixXd V = r.initial.Apply(V0);
  lap(&r.seconds.landmarks);
  if (expression) {
    say(fmt::format("rigid landmark fit on {} stable landmarks", present));
  } else {
    say(fmt::format("landmark fit: scale {:.3f}, {} of {} landmarks used", r.initial.scale,
                    std::count(r.landmark_used.begin(), r.landmark_used.end(), 1), present));
  }

  // 2. Rigid ICP on the face region.
  std::vector<int> face;
  for (int i = 0, k = 0; i < n; ++i) {
    if (tmpl.InFace(i) && k++ % o.rigid_stride == 0) face.push_back(i);
  }
  NicpOptions co = o.nicp;
  co.max_distance_mm = o.rigid_max_distance_mm;
  int rigid_steps = 0;
  std::vector<int> rigid_triangle;  // per face vertex, the last step's closest scan triangle
  for (int it = 0; it < o.rigid_iterations; ++it) {
    ++rigid_steps;
    Eigen::MatrixXd N = VertexNormals(V, tmpl.mesh.F);
    Eigen::MatrixXd P(face.size(), 3), Q(face.size(), 3), Nf(face.size(), 3);
    for (size_t k = 0; k < face.size(); ++k) {
      P.row(k) = V.row(face[k]);
      Nf.row(k) = N.row(face[k]);
    }
    std::vector<char> acc;
    Eigen::VectorXd dist;
    FindCorrespondences(P, Nf, scan, co, &Q, &acc, &dist, &rigid_triangle);
    Eigen::VectorXd wk(face.size());
    double sq = 0;
    int used = 0;
    for (size_t k = 0; k < face.size(); ++k) {
      wk[k] = acc[k] ? 1.0 : 0.0;
      if (acc[k]) {
        sq += dist[k] * dist[k];
        ++used;
      }
    }
    if (used < 100) return MakeError(ErrorCode::kFailedPrecondition, "register: the scan does not overlap the face");
    Similarity step = FitSimilarity(P, Q, wk, o.rigid_scale && !expression);
    V = step.Apply(V);
    r.rigid_rms_mm = std::sqrt(sq / used);
    double move = (step.R - Eigen::Matrix3d::Identity()).norm() * 100 + step.t.norm() + std::abs(step.scale - 1) * 100;
    if (move < 0.005) break;
  }
  say(fmt::format("rigid ICP: rms {:.3f} mm, {} steps", r.rigid_rms_mm, rigid_steps));
  lap(&r.seconds.rigid);
  if (expression) {
    // Landmarks far from the aligned start (a detector's wrong point, not the expression's motion) do
    // not guide the fits: the same rule as the neutral's robust Procrustes.
    const Eigen::MatrixXd at = tmpl.LandmarkPositions(V);
    std::vector<double> res;
    for (int l = 0; l < lms.rows(); ++l) {
      if (r.landmark_used[l]) res.push_back((lms.row(l) - at.row(l)).norm());
    }
    if (!res.empty()) {
      std::vector<double> sorted = res;
      std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
      const double thr = std::max(o.landmark_outlier_mm, 3 * sorted[sorted.size() / 2]);
      int dropped = 0;
      for (int l = 0; l < lms.rows(); ++l) {
        if (r.landmark_used[l] && (lms.row(l) - at.row(l)).norm() > thr) {
          r.landmark_used[l] = 0;
          ++dropped;
        }
      }
      say(fmt::format("{} of {} landmarks guide the expression fit ({} farther than {:.1f} mm from the start dropped)",
                      res.size() - dropped, res.size(), dropped, thr));
    }
  }

  // Which face vertices the scan's cameras could have seen, on the shape the fits start
  // from (the shape model and NICP leave the others out).
  std::vector<char> observed;
  if (o.observe.min_views > 0 && (!o.viewpoints.empty() || o.observe_generic)) {
    const std::vector<int>& face_all = tmpl.face_vertices;
    r.generic_viewpoints = o.viewpoints.empty();
    const Viewpoints views = r.generic_viewpoints ? FrontalViewpoints(FitSimilarity(V0, V, {}, true).R) : o.viewpoints;
    FR_ASSIGN_OR_RETURN(observed, ObservedVertices(V, tmpl.mesh.F, views, o.observe, face_all));
    for (int i : face_all) r.unobserved_face_vertices += !observed[i];
    // A frontal rig misses a tenth of the face (the nostrils, the lip junction, the ears' folds); cameras
    // that miss most of it are not the scan's, or not in its frame.
    if (2 * r.unobserved_face_vertices > static_cast<int>(face_all.size())) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("register: {} of {} face vertices are seen by fewer than {} of the {} cameras "
                                   "given: are they the scan's, in its frame and unit? (--calibration; "
                                   "--observe-views 0 turns the check and the mask off)",
                                   r.unobserved_face_vertices, face_all.size(), o.observe.min_views,
                                   views.centres_mm.size() + views.directions.size()));
    }
    say(fmt::format("{} of {} face vertices seen by fewer than {} of the {} {} give no data",
                    r.unobserved_face_vertices, face_all.size(), o.observe.min_views,
                    views.centres_mm.size() + views.directions.size(),
                    r.generic_viewpoints ? "generic frontal viewpoints" : "cameras"));
  }
  const std::vector<char>* mask = observed.empty() ? nullptr : &observed;

  // 3. Shape-model fit.
  struct Candidate {
    const char* name;
    const LinearShapeModel* model;
    double* misfit;  // where an expression's scan misfit is reported
  };
  std::vector<Candidate> models;
  LinearShapeModel identity, identity_field, transfer_field, additive_field;
  if (o.use_model && expression) {
    const bool additive = expr->additive.num_modes() > 0;
    // With the expression's own field (RegisterOptions::expression_field_rms_mm) beside its bases:
    // one set of local modes for both.
    const Eigen::SparseMatrix<double> field =
        NormalField(tmpl, o.model_field_support_mm, o.model_field_spacing_mm, o.expression_field_rms_mm);
    auto with_field = [&](const LinearShapeModel& basis, LinearShapeModel* out) {
      if (field.cols() == 0) return &basis;
      *out = WithLocalModes(basis, field);
      return static_cast<const LinearShapeModel*>(out);
    };
    if (o.expression_basis != ExpressionBasis::kAdditive || !additive) {
      models.push_back({"transfer", with_field(expr->model, &transfer_field), &r.expression_misfit_transfer_mm});
    }
    if (o.expression_basis != ExpressionBasis::kTransfer && additive) {
      models.push_back({"additive", with_field(expr->additive, &additive_field), &r.expression_misfit_additive_mm});
    }
  } else if (o.use_model) {
    identity = IdentityModel(tmpl, o.model.modes);
    if (o.model_field_rms_mm > 0)
      identity_field = WithLocalModes(
          identity, NormalField(tmpl, o.model_field_support_mm, o.model_field_spacing_mm, o.model_field_rms_mm));
    models.push_back({"identity", &identity, nullptr});
  }
  if (!models.empty() && models[0].model->num_modes() > 0) {
    Eigen::VectorXd lwm(lms.rows());
    for (int l = 0; l < lms.rows(); ++l) {
      lwm[l] = r.landmark_used[l] ? own_weight(l) : 0.0;
    }
    ModelFitOptions mo = o.model;
    if (expression) mo.fit_pose = false;  // the pose is rigid ICP's (see ModelFitOptions::fit_pose)
    double best = std::numeric_limits<double>::infinity();
    for (const auto& [name, model, misfit_out] : models) {
      // The pose so far: the start mapped onto V (an expression's start is exactly rigid-aligned to V;
      // a neutral's is the model's mean, which the similarity carries onto the landmark fit).
      Similarity pose = expression ? FitSimilarity(expr->shape, V, {}, false)
                                   : FitSimilarity(model->Shape(model->prior_mean), V, {}, true);
      FR_ASSIGN_OR_RETURN(auto fit, FitLinearModel(*model, tmpl, scan, pose, lms, lwm, mo, nullptr, mask));
      if (!expression && identity_field.num_modes() > model->num_modes()) {
        // Then the modes with the field, from the modes' pose (the pose still free). Started from the
        // mean shape instead, one dev subject in fifteen (seed 413) went to another minimum: model
        // stage 1.03 mm instead of 0.27 (the modes alone: 0.61).
        const ModelFit modes_only = fit;
        ModelFitOptions mf = mo;
        mf.iterations = o.model_field_iterations;
        FR_ASSIGN_OR_RETURN(fit,
                            FitLinearModel(identity_field, tmpl, scan, modes_only.pose, lms, lwm, mf, nullptr, mask));
        say(
            fmt::format("shape model: the {} modes alone rms {:.3f} mm; with the normal field ({} local modes, "
                        "{:.1f} mm prior rms)",
                        modes_only.coefficients.size(), modes_only.rms_mm,
                        identity_field.num_modes() - model->num_modes(), o.model_field_rms_mm));
      }
      double misfit = 0;
      if (expression) {
        misfit = *misfit_out = ScanMisfit(tmpl, scan, fit.V);
        say(fmt::format("expression model ({} basis): rms {:.3f} mm, scan misfit {:.3f} mm", name, fit.rms_mm, misfit));
      }
      if (misfit < best) {
        best = misfit;
        r.model = std::move(fit);
        if (expression) r.expression_basis = name;
      }
    }
    V = r.model.V;
    say(fmt::format("shape model: {} modes{}, rms {:.3f} mm, |c| {:.2f}", r.model.coefficients.size(),
                    expression ? " (" + r.expression_basis + " basis)" : "", r.model.rms_mm,
                    r.model.coefficients.norm()));
  }

  lap(&r.seconds.model);

  // 4. Non-rigid ICP.
  NicpInput in;
  in.V = &V;
  in.F = &tmpl.mesh.F;
  in.scan = &scan;
  in.vertex_weight.resize(n);
  for (int i = 0; i < n; ++i) {
    in.vertex_weight[i] = !tmpl.InFace(i) ? o.head_neck_weight : mask && !observed[i] ? 0.0 : o.face_weight;
  }
  const bool annotated = o.landmark_source == LandmarkSource::kAnnotated;
  std::vector<int> lm_ids;
  for (int l = 0; l < lms.rows(); ++l) {
    if (!lms.row(l).allFinite() || !r.landmark_used[l]) continue;
    if (expression && l <= 16 && !annotated) continue;  // a detector's contour slides with the jaw
    lm_ids.push_back(l);
  }
  in.landmark_targets.resize(lm_ids.size(), 3);
  in.landmark_weights.resize(lm_ids.size());
  r.landmark_model_mm.assign(lms.rows(), -1.0);
  r.landmark_model_weight.assign(lms.rows(), 1.0);
  // Only a model that expresses the surface can judge a landmark: its point-to-plane rms over the scan
  // within a quarter of the scale (a truncated or wrong model is off at the landmarks as much as the
  // detector is).
  const bool check_with_model = !annotated && o.detected_landmark_scale_mm > 0 && r.model.coefficients.size() > 0 &&
                                r.model.rms_mm <= 0.25 * o.detected_landmark_scale_mm;
  // The scale: the detector's shared error, or the model's typical disagreement with the landmarks
  // when that is larger (a model that cannot express the face is off at every landmark; then only a
  // landmark far beyond the others is doubted).
  double scale = o.detected_landmark_scale_mm;
  if (check_with_model && !lm_ids.empty()) {
    std::vector<double> d;
    for (int l : lm_ids) d.push_back(r.landmark_model_mm[l] = (V.row(tmpl.landmarks[l]) - lms.row(l)).norm());
    std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
    scale = std::max(scale, d[d.size() / 2]);
  }
  int doubted = 0;
  for (size_t k = 0; k < lm_ids.size(); ++k) {
    int l = lm_ids[k];
    in.landmark_vertices.push_back(tmpl.landmarks[l]);
    in.landmark_targets.row(k) = lms.row(l);
    in.landmark_weights[k] = own_weight(l);
    if (check_with_model) {
      const double d = r.landmark_model_mm[l];
      r.landmark_model_weight[l] = std::exp(-0.5 * d * d / (scale * scale));
      in.landmark_weights[k] *= r.landmark_model_weight[l];
      doubted += d > 2 * scale;
    }
  }
  if (doubted > 0) {
    say(
        fmt::format("{} detected landmark(s) farther than {:.1f} mm from the shape model's vertex guide NICP less "
                    "(--detected-landmark-scale)",
                    doubted, 2 * scale));
  }
  in.progress = [&](int level, int step, double motion) {
    Logger("recon.register")
        ->debug("non-rigid ICP: stiffness {} step {} max motion {:.3f} mm", o.nicp.stiffness[level], step, motion);
  };
  NicpOptions no = o.nicp;
  if (expression && !o.expression_mobile_landmarks) no.tangent_anchor = o.expression_tangent_anchor;
  if (annotated) no.landmark_final = no.landmark_weight;  // held: the landmarks are the correspondence
  auto nicp = NonRigidIcp(in, no);
  if (!nicp.ok()) return nicp.error();
  r.nicp = std::move(*nicp);
  lap(&r.seconds.nicp);
  if (mask) {  // what no camera saw was not measured: its distance to the scan is to a hole's fill
    for (int i = 0; i < n; ++i) {
      if (!observed[i]) {
        r.nicp.residual_mm[i] = -1;
        r.nicp.inlier[i] = 0;
      }
    }
    r.observed = std::move(observed);
  }
  r.tu = tmpl.mesh;
  r.tu.V = r.nicp.V;
  int inl = static_cast<int>(std::count(r.nicp.inlier.begin(), r.nicp.inlier.end(), 1));
  say(fmt::format(
      "non-rigid ICP: {} solves ({} factorisations, {} CG iterations), {} of {} vertices matched "
      "({:.1f} s closest points, {:.1f} s solves)",
      r.nicp.steps, r.nicp.factorizations, r.nicp.cg_iterations, inl, n, r.nicp.seconds_closest, r.nicp.seconds_solve));
  return r;
}

Result<ExpressionStart> MakeExpressionStart(const Template& tmpl, const Eigen::MatrixXd& neutral_tu,
                                            const std::map<std::string, double>& weights, double sigma) {
  const int n = tmpl.num_vertices();
  if (neutral_tu.rows() != n || neutral_tu.cols() != 3) {
    return MakeError(ErrorCode::kInvalidArgument, "expression start: the neutral TU mesh has the wrong size");
  }
  if (!(sigma > 0)) return MakeError(ErrorCode::kInvalidArgument, "expression start: sigma must be > 0");
  FR_ASSIGN_OR_RETURN(auto dt, DeformationTransfer::Create(tmpl.mesh.V, neutral_tu, tmpl.mesh.F));
  for (const auto& [name, wgt] : weights) {
    if (!tmpl.model->expression.count(name)) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("expression start: unknown blendshape '{}'", name));
    }
  }
  const auto& names = tmpl.model->expression_names;
  ExpressionStart es;
  es.model.mean = neutral_tu;
  es.model.basis.resize(3 * n, names.size());
  es.model.prior_mean.resize(names.size());
  es.model.prior_sigma = Eigen::VectorXd::Constant(names.size(), sigma);
  es.model.lower = Eigen::VectorXd::Zero(names.size());  // blendshape weights live in [0, 1]
  es.model.upper = Eigen::VectorXd::Ones(names.size());
  es.additive = es.model;  // same mean, prior and bounds
  for (size_t b = 0; b < names.size(); ++b) {
    FR_ASSIGN_OR_RETURN(auto posed, tmpl.Posed({{names[b], 1.0}}));
    FR_ASSIGN_OR_RETURN(auto moved, dt.Transfer(posed));
    const Eigen::MatrixXd d = moved - neutral_tu, offset = posed - tmpl.mesh.V;
    for (int i = 0; i < n; ++i) {
      es.model.basis.block<3, 1>(3 * i, b) = d.row(i).transpose();
      es.additive.basis.block<3, 1>(3 * i, b) = offset.row(i).transpose();
    }
    auto it = weights.find(names[b]);
    es.model.prior_mean[b] = es.additive.prior_mean[b] = it == weights.end() ? 0.0 : it->second;
  }
  // The start is the transfer of the whole expression (not the sum of the modes: transfer is not linear).
  FR_ASSIGN_OR_RETURN(auto posed, tmpl.Posed(weights));
  FR_ASSIGN_OR_RETURN(auto start, dt.Transfer(posed));
  es.shape = std::move(start);
  return es;
}

}  // namespace facerig::recon
