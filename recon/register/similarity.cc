#include "recon/register/similarity.h"

#include <Eigen/SVD>

#include <algorithm>
#include <vector>

namespace facerig::recon {

Eigen::MatrixXd Similarity::Apply(const Eigen::MatrixXd& X) const {
  Eigen::MatrixXd Y = (scale * (X * R.transpose())).rowwise() + t.transpose();
  return Y;
}

Similarity FitSimilarity(const Eigen::MatrixXd& src, const Eigen::MatrixXd& dst, const Eigen::VectorXd& weights,
                         bool with_scale) {
  const int n = static_cast<int>(src.rows());
  Eigen::VectorXd w = weights.size() == n ? weights : Eigen::VectorXd::Ones(n);
  double W = w.sum();
  Similarity S;
  if (n == 0 || W <= 0) return S;
  Eigen::Vector3d ms = (src.transpose() * w) / W, md = (dst.transpose() * w) / W;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  double var = 0;
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d a = src.row(i).transpose() - ms, b = dst.row(i).transpose() - md;
    C += w[i] * b * a.transpose();
    var += w[i] * a.squaredNorm();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(C, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  S.R = svd.matrixU() * D * svd.matrixV().transpose();
  S.scale = with_scale && var > 0 ? (svd.singularValues().asDiagonal() * D).trace() / var : 1.0;
  S.t = md - S.scale * S.R * ms;
  return S;
}

Similarity FitSimilarityRobust(const Eigen::MatrixXd& src, const Eigen::MatrixXd& dst, const Eigen::VectorXd& weights,
                               double min_threshold_mm, std::vector<char>* inlier, bool with_scale) {
  const int n = static_cast<int>(src.rows());
  Eigen::VectorXd w = weights.size() == n ? weights : Eigen::VectorXd::Ones(n);
  Similarity S = FitSimilarity(src, dst, w, with_scale);
  std::vector<char> keep(n, 1);
  for (int round = 0; round < 5; ++round) {
    std::vector<double> r(n);
    for (int i = 0; i < n; ++i) r[i] = (S.Apply(Eigen::Vector3d(src.row(i))) - dst.row(i).transpose()).norm();
    std::vector<double> sorted = r;
    std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
    double thr = std::max(min_threshold_mm, 3 * sorted[n / 2]);
    Eigen::VectorXd wk = w;
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      char k = r[i] <= thr;
      changed = changed || k != keep[i];
      keep[i] = k;
      if (!k) wk[i] = 0;
    }
    if (!changed && round > 0) break;
    S = FitSimilarity(src, dst, wk, with_scale);
  }
  if (inlier) *inlier = keep;
  return S;
}

}  // namespace facerig::recon
