// The reference surface of a scan: the smooth surface its displacement map is measured against
// (dpmap/displacement.h). It is the template's linear model fitted to the scan as a Loop
// subdivision surface rather than as a mesh through the scan:
//   X(c) = P (T + sum_k c_k B_k)            (#n by 3 mm, template frame)
// with T the template's neutral control mesh, B_k its identity modes (and, for an expression, its
// blendshape deltas Posed(b) - T), and P = LoopVertexOperator(F, n, levels): where each control
// vertex lands on the Loop surface. FitLinearModel then places X(c) on the scan (point-to-plane,
// MAP prior), so the control mesh T + sum c_k B_k has a Loop surface that runs through the scan.
// Why not the TU mesh itself: non-rigid ICP leaves vertex-scale normal noise (~0.04 mm on the
// simulated rig) that is as large as skin detail (~0.014 mm sd at test scale) and lands in the map;
// a model fit has errors only at the scale of its modes, which the map's height smoothing removes.
// The data term is robust (ModelFitOptions::robust_scale_mm): the surface follows the skin between
// the detail, not a least-squares average of skin and grooves.
// Normal field (neutral scans, field_rms_mm > 0): after the modes alone, the modes and a smooth field
// along the template's normals (model_fit.h's NormalField, as registration's shape-model stage uses
// it) are fitted from the modes' pose. Without it the 100 modes bend to explain a face's local
// departures (a nose tip, a cheekbone), their tangential part puts the control points where the
// face's are not, and a Loop surface over misplaced control points has vertex-scale ripples that
// normal offsets cannot take out (the follow stage below): on dev subjects 401-404 the map's
// correlation with the true detail rose from 0.16-0.62 to 0.43-0.80 (narrow face 0.36-0.67 to
// 0.44-0.78); on 405 it stayed at 0.15-0.17 (narrow face 0.49 to 0.51); the fit before the follow
// stage went from 0.26-0.51 mm rms to 0.07-0.18. Its prior rms is
// 2 mm, the upper end of what published 3DMMs leave on held-out scans (register.h uses 1 mm, the
// lower end, against landmarks and a sparser scan): this surface has to follow every shape that is
// not detail, and its data are dense. The expressions' identity prior (below) is the modes-alone
// fit's: a field-fit's modes share the shape with the field, and an expression's modes have no field.
// Follow stage (neutral scans, follow_scale_mm > 0): the model cannot express a face outside its span
// (on the simulator's out-of-model subjects it leaves 0.4 mm rms, against ~0.01 mm of pore detail),
// and the map would take that shape as detail. So the fitted control mesh C0 then moves along its
// vertex normals n_v by a smooth scalar field delta (#n):
//   C = C0 + diag(delta) N,  Y = S C  (S: the `levels` Loop steps, #fine by #n; Y the surface's vertices)
//   min_delta  sum_k w_k (m_k . (Y_k - p_k))^2 + lambda |L delta|^2 + eps |delta|^2
// p_k the scan point closest to Y_k (within max_distance_mm, not on the scan's boundary), m_k the
// Loop surface's normal there, w_k Cauchy weights (IRLS over `follow_iterations`, the scale falling to
// fit.robust_scale_mm), L the uniform umbrella Laplacian of the control mesh. lambda sets the scale:
// for a plane wave of wavelength l on a mesh of edge h, |L delta| ~ (2 pi h / l)^2 / 4 |delta|, so with
// rho = 4^levels samples per control vertex the response is rho / (rho + lambda (2 pi h / l)^4 / 16),
// one half at l = follow_scale_mm when lambda = 16 rho (follow_scale_mm / (2 pi h))^4 (h the mean
// control edge). Shape wider than follow_scale_mm is followed; detail narrower stays for the map.
// Expressions do not follow: their folds (2-4 mm across, up to 0.5 mm deep) are what their maps are
// for, and a surface that follows at a scale that keeps the out-of-model shape out also takes the
// folds in (on a dev subject, smile's map correlation with the true detail fell from 0.97 to 0.72).
// Expressions over the neutral (expression_over_neutral, with a neutral reference): the model's mean
// is the neutral's modes-alone shape T + sum c_k B_k (c = the neutral's ReferenceSurface::identity)
// moved along its vertex normals by the neutral's departure_mm (what its field and follow stage added
// to that shape), so the face's own shape carries into every expression; the blendshape deltas are
// added at the modes-alone shape's vertices. Why the normal projection over the modes-alone shape and
// not the neutral's control mesh itself: the field lets the control points slide along the skin
// (0.05 mm mean on an in-span neutral, against 0.03 for the modes alone), and per-vertex deltas of a
// few mm applied at slid points miss by about as much as the skin detail (with the control mesh
// itself, in-span smile / brow_raiser fell from 0.97 / 0.94 to 0.87 / 0.77 on a dev subject; with the
// projection they stay at 0.97 / 0.94). On dev subjects 401-403 and 411 the expressions' maps then
// rebuild the scan within 0.040-0.092 mm instead of 0.12-0.25 and correlate 0.04-0.25 instead of
// 0.02-0.12. An expression field (the normal field on the expression too) took out more of the
// out-of-model expression (smile / brow_raiser 0.19 / 0.15 at 2 mm on dev seed 411) but took in-span
// brow_raiser's forehead folds with it (0.94 -> 0.82) and is not used.
// Gate (tu_gate_mm): the registration has already decided which of the scan is this face's skin, and
// the reference uses only what it kept: sample k (a control vertex's limit point in the model fits, a
// fine vertex in the follow stage) takes its scan point only within tu_gate_mm of the same sample of
// the TU mesh's Loop surface (same topology, same operator). Multi-view stereo closes what no camera
// sees (Poisson caps over the nostrils, between the lips, in the eyelids' seam); NICP, whose final
// Welsch scale is 1 mm (nicp.h), leaves its vertices behind them, but without the gate the template's
// nostril interior (30 mm behind the nose tip) crept onto the cap one max_distance_mm per round: on a
// dev subject's 1/16-scale MVS scan the neutral's departure reached 8-10 mm inside the nostrils and
// -7 mm at a lip corner (the reference's control mesh there up to 6.7 mm from the TU's; 4.7 with the
// gate, the rest of the narrow face 1.08 -> 0.80 mm mean), and every expression's model inherits the
// departure. 3 mm is three of NICP's final scales (its weight there is 1 %); on skin that the scan
// sees, the TU's residual is a few tenths of a millimetre and the gate never binds (on the sim's truth
// scans dpmap_test's figures moved by under 0.01).
// Prior: neutral scans c_id ~ N(0, 1); expressions c_id ~ N(c_id of the subject's neutral reference
// (its modes-alone fit: ReferenceSurface::identity), identity_sigma^2) (or N(0, 1) without one; over
// the neutral, the same prior on the departures from it), c_blend ~ N(w_b, expression_sigma^2) with
// w_b the expression's weights. Units: mm.
#pragma once

#include <Eigen/Core>
#include <map>
#include <string>

#include "common/base/result.h"
#include "recon/geom/surface_index.h"
#include "recon/mesh/mesh.h"
#include "recon/register/model_fit.h"
#include "recon/template/template.h"

namespace facerig::recon {

struct ReferenceOptions {
  int levels = 2;            // Loop steps of the surface (= the displacement map's base_levels)
  int identity_modes = 100;  // at most the template's
  // Expressions: prior sd of identity around the neutral's coefficients.
  double identity_sigma = 0.3;
  // Expressions: prior sd of blendshape weights around the expression's.
  double expression_sigma = 0.3;
  // Correspondences, iterations, noise levels. Robust by default (Cauchy, 0.04 mm): the scan's detail
  // is one-sided and local (pores are pits, folds are grooves up to 0.5 mm deep), and a least-squares
  // fit bends the model's broad modes into it, which the map then misses (correlation with the true
  // detail 0.87 / 0.89 least squares, 0.93 / 0.91 robust: smile / brow_raiser, issue #4's note).
  ModelFitOptions fit = RobustFit(0.04);
  // Follow stage (above, neutral scans): wavelength (mm) at which the surface follows the scan's shape
  // by one half; 0 = the model fit only. A neutral's detail is pores (0.3 mm) and fine lines (1.2-2.4
  // mm wavelength); the model's misses are 6-25 mm bumps.
  double follow_scale_mm = 4.0;
  int follow_iterations = 4;     // IRLS rounds, each a fresh correspondence search
  double max_distance_mm = 3.0;  // scan points further than this from the surface are not used
  // Every stage (header, "Gate"): a scan point is used for a sample only within this distance (mm) of
  // where the TU mesh's own Loop surface puts that sample; 0 = off.
  double tu_gate_mm = 3.0;
  // Neutral scans: the normal field (header; model_fit.h's NormalField), fitted with the modes after
  // the modes alone. 0 = off (the modes alone, then the follow stage).
  double field_rms_mm = 2.0;     // prior rms of the field over the face
  double field_support_mm = 50;  // each local mode's radius
  double field_spacing_mm = 15;  // between the local modes' centres
  int field_iterations = 8;      // of the fit with the field
  // Expressions with a neutral reference that has departure_mm: the model's mean is the neutral's
  // modes-alone shape plus that departure (the subject's own shape), not the modes' shape alone.
  bool expression_over_neutral = true;
  static ModelFitOptions RobustFit(double scale_mm) {
    ModelFitOptions f;
    f.robust_scale_mm = scale_mm;
    f.head_neck_weight = 0;  // the map covers the face; a fit there needs no scalp
    return f;
  }
  Status Check() const;
};

struct ReferenceSurface {
  Mesh control;  // template topology and UVs, scan frame (mm): Loop it `levels` times
  int levels = 2;
  Eigen::VectorXd identity;    // #identity_modes coefficients (a neutral's: of the modes-alone fit)
  Eigen::VectorXd expression;  // #blendshapes (template order); empty for a neutral scan
  double rms_mm = 0;           // point-to-plane rms of the fit (includes the scan's own detail)
  double model_rms_mm = 0;     // the same for the model fit alone, before the follow stage
  double follow_rms_mm = 0;    // rms of the follow stage's offsets delta over the face (0 without it)
  Eigen::VectorXd offsets;     // #n: the follow stage's delta (mm along the control normals), or empty
  // Neutral scans: #n, the surface's departure from the modes-alone fit along that fit's vertex
  // normals (mm, template frame): the field's and the follow stage's share of its shape. Empty for
  // an expression.
  Eigen::VectorXd departure_mm;
};

// Fits the reference of `scan`. `tu` (the scan's registered TU mesh) gives the start pose.
// `weights` = the expression's blendshape weights, or null for a neutral scan; `neutral` = the
// subject's neutral reference (optional, expressions only).
Result<ReferenceSurface> FitReferenceSurface(const Template& tmpl, const SurfaceIndex& scan,
                                             const Mesh& tu,
                                             const std::map<std::string, double>* weights,
                                             const ReferenceSurface* neutral,
                                             const ReferenceOptions& options);

}  // namespace facerig::recon
