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
// Prior: neutral scans c_id ~ N(0, 1); expressions c_id ~ N(c_id of the subject's neutral
// reference, identity_sigma^2) (or N(0, 1) without one), c_blend ~ N(w_b, expression_sigma^2) with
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
  Eigen::VectorXd identity;    // #identity_modes coefficients
  Eigen::VectorXd expression;  // #blendshapes (template order); empty for a neutral scan
  double rms_mm = 0;           // point-to-plane rms of the fit (includes the scan's own detail)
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
