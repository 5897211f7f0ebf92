// Fitting the bilinear model to a TU mesh (template topology): identity, expression and a rigid pose.
//
//   min_{w, x, R, t}  sum_{v in mask} |R^T (y_v - t) - V(w, x)_v|^2 + lambda sum_k (w_k - mu_k)^2 / var_k
//   V(w, x) = C_0 w + sum_{e>0} x_e (C_e - C_0) w      (bilinear_model.h; x_0 = 1, x_e in [0, 1])
// y the mesh's vertices (mm), mu / var the model's id_mean / id_var, lambda the prior weight (mm^2).
// Block coordinate descent from w = mu, x = 0: rigid (Umeyama, no scale) onto the current fit;
// identity (linear least squares with the Gaussian prior, K by K normal equations); expression
// (bounded least squares, recon/rig/bounded_ls.h). `identity_rank` uses the model's first k
// identity components (the representation-power curve: 50 vs 300, FaceScape figure 3).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "common/base/result.h"
#include "recon/bilinear/bilinear_model.h"

namespace facerig::recon {

struct FitOptions {
  int identity_rank = 0;       // 0 = the model's rank; else <= it
  int iterations = 6;          // rigid / identity / expression rounds
  double prior_mm2 = 1.0;      // lambda
  bool fit_expression = true;  // false: x = 0 (a neutral)
  bool rigid = true;
  Status Check() const;
};

struct FitResult {
  Eigen::VectorXd identity;    // k
  Eigen::VectorXd expression;  // 52, x_0 = 1
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::MatrixXd fitted;             // #V by 3 mm, in the mesh's frame
  double rms_mm = 0;                  // over the mask
  double mean_mm = 0;                 // mean vertex distance over the mask
  std::vector<double> per_vertex_mm;  // #V (0 outside the mask)
};

// `mask`: vertices that count (empty = all).
Result<FitResult> FitBilinear(const BilinearModel& model, const Eigen::MatrixXd& mesh, const std::vector<int>& mask,
                              const FitOptions& options = {});

// The core's rows at a mask for the first k identity components, per expression in residual form
// (Cm[0] = C_0, Cm[e] = C_e - C_0; each 3 #mask by k): made once, then reused for many meshes.
struct MaskedCore {
  std::vector<int> mask;
  int k = 0;
  std::vector<Eigen::MatrixXd> Cm;
};
// `identity_rank` 0 = the model's rank.
Result<MaskedCore> MakeMaskedCore(const BilinearModel& model, const std::vector<int>& mask, int identity_rank);
// The fit with a prepared core (options.identity_rank is the core's).
Result<FitResult> FitBilinear(const BilinearModel& model, const MaskedCore& core, const Eigen::MatrixXd& mesh,
                              const FitOptions& options = {});

}  // namespace facerig::recon
