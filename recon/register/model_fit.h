// Linear shape-model fit: the first non-rigid stage of registration. For a neutral scan the model is
// the template's identity modes (ICT's PCA of light-stage scans), which span plausible heads; for an
// expression it is the subject's neutral TU mesh plus the template's blendshapes carried onto it by
// deformation transfer. Fitting coefficients gets the TU mesh close to the subject without the
// tangential sliding that a purely local fit (NICP) suffers from.
//
// Model:  X_i(c) = s R (T_i + sum_k c_k B_k,i) + t       (#n by 3 mm; T mean shape, B_k mode k)
// Energy for fixed correspondences u_i with scan normals m_i (point-to-plane), landmarks p_l, as a
// MAP estimate with c_k ~ N(mu_k, sigma_k^2), data noise sigma_d and landmark noise sigma_l (mm):
//   E(c) = sum_i w_i (m_i . (X_i(c) - u_i))^2 / sigma_d^2 + sum_l b_l |X_l(c) - p_l|^2 / sigma_l^2
//        + sum_k ((c_k - mu_k) / sigma_k)^2
// Each iteration takes new correspondences, then one Gauss-Newton step in (c, omega, tau) jointly: c
// enters linearly, and the pose is updated by a small rotation omega about the shape's centroid and a
// translation tau (linearised, then applied as an exact rotation). The scale s is fixed to 1: the
// modes carry head size (letting s free trades off against them). A model with bounds (blendshape
// weights live in [0, 1]) solves each step as a box-constrained quadratic program (active set on c).
// w_i is 1 on the face region and head_neck_weight on the head and neck next to it: the surface under
// the chin is what fixes the chin's height, which the face region alone sees only edge-on.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <vector>

#include "common/base/result.h"
#include "recon/geom/surface_index.h"
#include "recon/register/similarity.h"
#include "recon/template/template.h"

namespace facerig::recon {

struct LinearShapeModel {
  Eigen::MatrixXd mean;          // #n by 3 mm
  Eigen::MatrixXd basis;         // #3n by #m_d: mode k as column (x0, y0, z0, x1, ...), mm per unit
  // Optional local modes after the dense ones (NormalField, WithLocalModes): mode m_d + j is column j, each
  // nonzero over a patch of the surface only. #3n by #m_s, or empty.
  Eigen::SparseMatrix<double> sparse;
  Eigen::VectorXd prior_mean;    // #m = #m_d + #m_s
  Eigen::VectorXd prior_sigma;   // #m, > 0
  Eigen::VectorXd lower, upper;  // #m bounds on c (lower <= upper), or both empty = unbounded
  int num_dense() const { return static_cast<int>(basis.cols()); }
  int num_modes() const { return static_cast<int>(basis.cols() + sparse.cols()); }
  Eigen::MatrixXd Shape(const Eigen::VectorXd& c) const;  // #n by 3 mm
};

// The first `modes` identity modes of the template, prior N(0, 1).
LinearShapeModel IdentityModel(const Template& tmpl, int modes);

// `base` plus a smooth field along the template's vertex normals n_i (a face's departure from any
// linear model), as local modes: one per centre x_c (face vertices of the template frame,
// farthest-point sampled `spacing_mm` apart), Wendland's compactly supported C2 function
//   B_c,i = sigma psi(|x_i - x_c| / support_mm) n_i,   psi(q) = (1 - q)^4 (4 q + 1) for q < 1, else 0
// (mm per unit, prior N(0, 1)). sigma makes the field's prior rms over the face vertices `rms_mm`:
// sigma = rms_mm / sqrt(mean_i sum_c psi_ic^2).
// Why: a 100-mode model leaves about 1-2 mm rms on held-out real scans (the generalisation curves of
// published 3DMMs). Without terms for that residual, the fit explains a local difference (a nose
// tip, a cheekbone) by bending the global modes, and their tangential part (where the face's points
// lie along the skin) is then wrong where the scan shows nothing amiss. With them, the local
// difference costs its own prior instead. The field moves points along the normal only: the
// tangential placement stays the modes'.
// NormalField builds the local modes (#3n by #centres; empty without a face region or with a size
// <= 0); they depend on the template alone, so one set serves every base of a registration.
// WithLocalModes appends them to `base` with prior N(0, 1) (and, for a bounded base, bounds that never
// bind).
Eigen::SparseMatrix<double> NormalField(const Template& tmpl, double support_mm, double spacing_mm, double rms_mm);
LinearShapeModel WithLocalModes(const LinearShapeModel& base, const Eigen::SparseMatrix<double>& modes);

struct ModelFitOptions {
  int modes = 100;               // identity modes used for neutral scans (at most the template's)
  int iterations = 15;           // alternations of correspondences / coefficients / similarity
  double data_sigma_mm = 0.5;    // sigma_d: model misfit + scan noise per point
  double landmark_sigma_mm = 2;  // sigma_l: landmark error
  double max_distance_mm = 10;   // correspondence cut-off
  double max_normal_angle_deg = 60;
  double head_neck_weight = 0.5; // w_i of the template's head and neck vertices near the face (face: 1;
                                 // 0 = face only)
  double head_neck_margin_mm = 30;  // ... those within this of a face vertex (template frame): under
                                    // the chin, the jaw's edge, the hairline. Not the whole scalp: a
                                    // model that cannot express the subject would bend to fit the skull.
  bool fit_pose = true;          // refine the pose with c; false = keep `initial` (an expression's pose
                                 // comes from rigid ICP: a head pitch and jaw blendshapes trade off)
  double robust_scale_mm = 0;    // > 0: each point's w_i *= 1 / (1 + (r_i / scale)^2) (Cauchy, r_i its
                                 // current point-to-plane residual) in the second half of the
                                 // iterations (the first converge by least squares): skin detail
                                 // (folds, pores) does not pull a smooth model into it; 0 = off
  double gate_mm = 0;            // > 0 with FitLinearModel's `gate`: vertex i's correspondence is used
                                 // only within this distance of gate row i (mm); 0 = off
  Status Check() const;
};

struct ModelFit {
  Eigen::VectorXd coefficients;  // #modes
  Similarity pose;               // template frame -> scan
  Eigen::MatrixXd V;             // #n by 3 mm: the fitted shape in the scan frame
  double rms_mm = 0;             // point-to-plane rms over accepted correspondences at the end
};

// `initial`: model frame -> scan similarity (from landmarks and rigid ICP); `landmarks` #68 by 3 mm
// with NaN rows for missing ones, `landmark_weights` #68 (0 = unused). The template gives the
// triangles, the face region (the vertices that give data) and the landmark vertices. `gate`
// (optional, #n by 3 mm, scan frame): where each vertex's scan point may be (options.gate_mm).
// `observed` (optional, #n): 0 = vertex i gives no data (no camera saw it: observability.h).
Result<ModelFit> FitLinearModel(const LinearShapeModel& model, const Template& tmpl, const SurfaceIndex& scan,
                                const Similarity& initial, const Eigen::MatrixXd& landmarks,
                                const Eigen::VectorXd& landmark_weights, const ModelFitOptions& options,
                                const Eigen::MatrixXd* gate = nullptr, const std::vector<char>* observed = nullptr);

}  // namespace facerig::recon
