// Box-constrained convex quadratics, solved with Ceres (bounds on the parameter block):
//   min_x  1/2 x^T H x - g^T x   subject to lo <= x <= hi   (H symmetric positive definite, n by n)
// posed to Ceres as the least-squares residual r(x) = L^T x - L^-1 g with H = L L^T, whose squared
// norm is x^T H x - 2 g^T x + const. Used by the rig's weight step and the bilinear model's
// expression fit.
#pragma once

#include <Eigen/Core>

#include "common/base/result.h"

namespace facerig::recon {

Result<Eigen::VectorXd> SolveBoundedQuadratic(const Eigen::MatrixXd& H, const Eigen::VectorXd& g,
                                              const Eigen::VectorXd& x0, double lo, double hi);

}  // namespace facerig::recon
