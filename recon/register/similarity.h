// Least-squares similarity between corresponding point sets (Umeyama 1991):
//   minimise sum_i w_i |dst_i - (s R src_i + t)|^2,   R in SO(3), s > 0 (or s = 1 when rigid).
// Shapes: src, dst are #N by 3 (mm); weights #N (empty = all 1).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace facerig::recon {

struct Similarity {
  double scale = 1;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();  // mm

  Eigen::Vector3d Apply(const Eigen::Vector3d& x) const { return scale * (R * x) + t; }
  // Applies to each row of a #N by 3 matrix.
  Eigen::MatrixXd Apply(const Eigen::MatrixXd& X) const;
};

Similarity FitSimilarity(const Eigen::MatrixXd& src, const Eigen::MatrixXd& dst, const Eigen::VectorXd& weights = {},
                         bool with_scale = true);

// FitSimilarity with the worst pairs dropped: repeated fits, each ignoring pairs whose residual
// exceeds max(`min_threshold_mm`, 3 x the median residual). `inlier` (optional, #N) receives 1 for
// pairs kept. `with_scale` = false fits a rigid motion.
Similarity FitSimilarityRobust(const Eigen::MatrixXd& src, const Eigen::MatrixXd& dst, const Eigen::VectorXd& weights,
                               double min_threshold_mm, std::vector<char>* inlier = nullptr, bool with_scale = true);

}  // namespace facerig::recon
