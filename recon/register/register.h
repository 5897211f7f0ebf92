// Registration of a scan to the template: the TU (topologically uniform) mesh.
//   1. similarity Procrustes (Umeyama) of the template's landmarks onto the scan's, robust to bad ones;
//   2. rigid ICP (optionally with scale) of the template's face region to the scan;
//   3. the shape-model fit (model_fit.h): identity coefficients of the template's PCA modes;
//   4. optimal-step non-rigid ICP (nicp.h) with region weights and a fading landmark term, for what
//      the model cannot express.
// For an expression, the start is the subject's neutral TU mesh carried into the expression by
// deformation transfer (transfer.h); step 1 is then a rigid fit on the stable landmarks (eye corners,
// nose), step 2 as before, step 3 fits the expression model (its blendshape weights, bounded to
// [0, 1], around the expression's) with the pose held at step 2's. Units: mm.
// An expression's model has two bases (MakeExpressionStart): the template's blendshapes carried onto the
// subject by deformation transfer, and the same blendshapes added as offsets (the ICT model's own
// identity-independent convention). By default both are fitted and the one closer to the scan is kept
// (ExpressionBasis::kBest); the choice is in Registration::expression_basis.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/geom/observability.h"
#include "recon/geom/surface_index.h"
#include "recon/mesh/mesh.h"
#include "recon/register/model_fit.h"
#include "recon/register/nicp.h"
#include "recon/register/similarity.h"
#include "recon/template/template.h"
#include "recon/transfer/deformation_transfer.h"

namespace facerig::recon {

// The expression model's modes (see ExpressionStart).
enum class ExpressionBasis {
  kTransfer,  // DT(template + blend_b) - neutral_tu
  kAdditive,  // 10 * blend_b, the template's own offset (mm)
  kBest,      // fit both, keep the one with the lower scan misfit (ScanMisfit)
};
const char* ExpressionBasisName(ExpressionBasis b);

// Where the scan's landmarks came from: how far the fit trusts them (issue #13 part 2).
enum class LandmarkSource {
  kDetected,   // a detector's points (2D detections triangulated or snapped onto the scan), millimetres
               // off: they align the start and fade during NICP (NicpOptions::landmark_final); an
               // expression's jaw contour (0..16) does not guide NICP
  kAnnotated,  // placed on the scan (a landmark file, or the simulator's truth in an ablation): they are
               // the correspondence. NICP's landmark term keeps NicpOptions::landmark_weight through the
               // whole stiffness schedule, so landmark vertices stay on them when the data term would
               // slide the mesh along the skin, and the jaw contour guides expressions too
};
const char* LandmarkSourceName(LandmarkSource s);

// The shape-model stage's defaults in registration: ModelFitOptions' with the robust data term on at the
// data noise scale (robust_scale_mm = data_sigma_mm). A face's own shape that the modes cannot express
// (a nose, a chin, a cheekbone of its own) then leaves a residual instead of bending the whole model
// towards it, which would move every vertex along the skin where no later stage sees it.
inline ModelFitOptions RegistrationModelFitOptions() {
  ModelFitOptions m;
  m.robust_scale_mm = m.data_sigma_mm;
  return m;
}

struct RegisterOptions {
  LandmarkSource landmark_source = LandmarkSource::kDetected;
  ModelFitOptions model = RegistrationModelFitOptions();  // the shape-model stage
  bool use_model = true;            // run it (neutral scans; needs the template's identity modes)
  // Neutral scans: the shape-model stage fits a smooth field along the normals beside the identity
  // modes (NormalField in model_fit.h): its prior rms (mm; 0 = off: the modes alone), the support
  // of its local functions (mm) and their spacing (mm). 1 mm: the low end of what published 3DMMs
  // leave on held-out scans. 50 mm support: a cheekbone or a nose, not a pore or a fold, and wide
  // enough that at the spacing each point sees about 35 of them (a field without ripple).
  double model_field_rms_mm = 1.0;
  double model_field_support_mm = 50;
  double model_field_spacing_mm = 15;
  // Iterations of the fit with the field, after the modes' own (ModelFitOptions::iterations): it
  // starts from their pose. 8: on dev seeds 401-415 the same TU meshes as 15 (within 0.005 mm),
  // and issue #13's 50k-vertex case in 1.62 s instead of 2.16 (register_bench).
  int model_field_iterations = 8;
  // Expressions: the same field beside the expression's bases, prior rms (mm; 0 = off). The bases
  // start from the subject's own neutral TU mesh, which already carries the face's departure from
  // the modes; what is left is the performance's (correctives, soft tissue), smaller. 0.3 mm: on dev
  // seeds 406-410 the expressions' TU face mean 0.328 -> 0.325 mm and the worst landmark vertex
  // 1.61 -> 1.42 mm against none (1 mm cost 0.03 mm of face mean on the test seeds).
  double expression_field_rms_mm = 0.3;
  NicpOptions nicp;                 // the non-rigid stage
  // Observability (observability.h): a face vertex that fewer than `observe.min_views` of the scan's
  // viewpoints see on the shape the fits start from (after rigid ICP) gives no data to the shape-model
  // stage or NICP; the model and NICP's stiffness place it from its neighbours. A scanner cannot
  // measure what its cameras do not see: MVS closes a nostril or the junction of closed lips with a
  // smooth cap, and a fit pulled onto the cap is wrong by its depth. It takes knowing how the scan was
  // made: `viewpoints` are the cameras that took it (centres in the scan's frame; `recon session`
  // passes its calibration's for its MVS scans); without them, `observe_generic` assumes a frontal rig
  // (FrontalViewpoints(), carried into the scan by the start's pose), and otherwise the scan is taken
  // as measured wherever it has surface (a scan file of unknown origin). observe.min_views = 0: off.
  Viewpoints viewpoints;
  bool observe_generic = false;
  ObservabilityOptions observe;
  int rigid_iterations = 30;        // rigid ICP steps at most
  int rigid_stride = 4;             // rigid ICP uses every rigid_stride-th face vertex (1 = all): a
                                    // similarity has 7 unknowns, 2,350 points fix it as well as 9,400
  bool rigid_scale = true;          // let rigid ICP adjust scale (neutral only; expressions keep it)
  double rigid_max_distance_mm = 15;  // rigid ICP correspondence cut-off
  double face_weight = 1.0;         // NICP data weight of face vertices
  double head_neck_weight = 0.5;    // ... of scalp and neck vertices (hair, collars, crops)
  double contour_landmark_weight = 0.2;  // jawline landmarks 0..16 slide with pose: trust them less
  double landmark_outlier_mm = 12;  // Procrustes drops landmarks farther than this after the fit
  // LandmarkSource::kDetected: after the shape-model stage each landmark's NICP weight is multiplied by
  // exp(-r^2 / (2 s^2)), r its distance from the model's landmark vertex and s this (mm; 0 = off). The
  // model, fitted to the whole surface and all the landmarks, puts a vertex where the face's shape
  // says; a detected point several s from it is the detector's miss (a mouth corner on the lip's
  // shadow), which NICP would otherwise drag the skin towards. s is the detector's shared error
  // (AutoLandmarkOptions::shared_error_mm, ModelFitOptions::landmark_sigma_mm); when the landmarks'
  // median distance from the model is larger, s is that median. Applied only when the model's
  // point-to-plane rms over the scan is within s / 4 (a model that cannot express the surface cannot
  // judge a landmark either).
  double detected_landmark_scale_mm = 2.0;
  // Expressions: whether the mobile landmarks (mouth, brows, eyelids) guide the model fit and NICP, or
  // only the stable ones (eye corners, nose bridge) do. Hand-placed or exact landmarks: all. A 2D
  // detector's mobile points drift towards its training shapes on unfamiliar expressions (by
  // centimetres at the mouth corners), and the subject's own neutral already gives a close start.
  bool expression_mobile_landmarks = true;
  // Expressions guided by the stable landmarks only: NicpOptions::tangent_anchor of the non-rigid
  // stage (never applied with mobile landmarks, which hold the skin's position themselves); 0 = off,
  // dimensionless like the data weights. Off by default: it holds the model fit's position along the
  // skin, which helps where that fit is right and costs where it is not (on the demo subject it did
  // more harm than good).
  double expression_tangent_anchor = 0;
  // Expressions: the model stage's basis. hw_sim poses expressions with the offsets, so on the
  // simulated rig the offset basis usually wins; on real faces which one fits better is the scan's
  // to say, hence kBest.
  ExpressionBasis expression_basis = ExpressionBasis::kBest;
  Status Check() const;
};

struct Registration {
  Mesh tu;                          // the TU mesh: template topology and UVs, registered positions (mm)
  Similarity initial;               // template -> scan from the landmarks
  std::vector<char> landmark_used;  // #68: landmark kept by the robust Procrustes
  std::vector<char> landmark_ignored;  // #68: present but left out by policy (expression_mobile_landmarks)
  // #68: distance of each given landmark to the scan's surface, mm (-1 missing, or farther than 50 mm):
  // a landmark off the surface (in a hole, beyond a crop) cannot hold its vertex.
  std::vector<double> landmark_scan_distance_mm;
  std::vector<double> landmark_confidence;  // #68: the confidence each landmark was given (1 when none was)
  // #68: detected landmarks' distance from the shape model's landmark vertex, mm, and the NICP weight
  // factor it gave (RegisterOptions::detected_landmark_scale_mm); -1 / 1 where not applied.
  std::vector<double> landmark_model_mm, landmark_model_weight;
  LandmarkSource landmark_source = LandmarkSource::kDetected;  // how far the landmarks were trusted
  ModelFit model;                   // empty coefficients when skipped
  NicpResult nicp;
  double rigid_rms_mm = 0;          // after rigid ICP
  int unobserved_face_vertices = 0;  // face vertices without data: too few cameras saw them (RegisterOptions::observe)
  bool generic_viewpoints = false;   // true: FrontalViewpoints() stood in for the scan's cameras
  // #n when the observability mask was applied (RegisterOptions::viewpoints): 1 = seen by enough
  // cameras; 0 = gave no data, and its NICP residual is -1 and inlier 0 (not measured). Empty = off.
  std::vector<char> observed;
  // Wall time of each stage (s): landmark fit, rigid ICP, shape model (both bases for an expression
  // with kBest), non-rigid ICP (its closest points and solves are in `nicp`).
  struct StageSeconds {
    double landmarks = 0, rigid = 0, model = 0, nicp = 0;
  } seconds;
  std::string expression_basis;     // expressions: the basis the model stage kept ("transfer", "additive")
  double expression_misfit_transfer_mm = -1,
         expression_misfit_additive_mm = -1;  // ScanMisfit of each fit (-1: not fitted)
};

// An expression's start: the subject's neutral TU mesh carried into the expression, and the linear
// models around it (see MakeExpressionStart).
struct ExpressionStart {
  Eigen::MatrixXd shape;     // #n by 3 mm
  LinearShapeModel model;    // the transfer basis; empty basis = skip the model stage
  LinearShapeModel additive;  // the offset basis (same mean, prior and bounds); empty = transfer only
};

// `scan_landmarks` is #68 by 3 mm in the template's landmark order; rows with NaN are missing.
// Without `expression` the scan is taken as neutral: the start is the template and the model is its
// identity modes. With it, the start and model come from there and the alignment is rigid.
// `landmark_confidence` (#68 in [0, 1], or empty = 1 each) is how far each landmark itself is trusted,
// e.g. a triangulated point's from its views' agreement (AutoLandmarks::confidence): it multiplies
// that landmark's weight in every stage (the similarity, the shape model, NICP), on top of its
// source's trust (RegisterOptions::landmark_source) and the jaw contour's weight; 0 = not used.
Result<Registration> RegisterScan(const Template& tmpl, const SurfaceIndex& scan, const Eigen::MatrixXd& scan_landmarks,
                                  const Eigen::VectorXd& landmark_confidence, const RegisterOptions& options,
                                  const ExpressionStart* expression = nullptr,
                                  const std::function<void(const std::string&)>& progress = {});
// The same with every landmark's confidence 1.
Result<Registration> RegisterScan(const Template& tmpl, const SurfaceIndex& scan, const Eigen::MatrixXd& scan_landmarks,
                                  const RegisterOptions& options, const ExpressionStart* expression = nullptr,
                                  const std::function<void(const std::string&)>& progress = {});

// The expression models of a subject: mean = `neutral_tu` (#n by 3 mm), one mode per template
// blendshape b, prior N(w_b, sigma^2) with w_b the expression's weight (0 if unused), bounds [0, 1] (a
// blendshape weight below 0 is no expression at all). Transfer basis: DT(template + blend_b) -
// neutral_tu (deformation transfer onto the subject); additive basis: 10 * blend_b (the template posed
// with b at 1 minus the template, the same for every subject).
// The start shape is the transfer of the whole expression. `weights`: blendshape name -> weight of
// the expression definition.
Result<ExpressionStart> MakeExpressionStart(const Template& tmpl, const Eigen::MatrixXd& neutral_tu,
                                            const std::map<std::string, double>& weights, double sigma = 0.3);

// How far `V` (#n by 3 mm, template topology) is from the scan: the rms over the template's face
// vertices of the closest-point distance, each clamped to `cutoff_mm` (a vertex with no scan within
// it counts as the cut-off), so that fits with different accepted correspondences compare fairly.
double ScanMisfit(const Template& tmpl, const SurfaceIndex& scan, const Eigen::MatrixXd& V, double cutoff_mm = 5);

}  // namespace facerig::recon
