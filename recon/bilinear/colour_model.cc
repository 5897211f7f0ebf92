#include "recon/bilinear/colour_model.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <cmath>

#include "recon/bilinear/bilinear_model.h"

namespace facerig::recon {

Eigen::VectorXd ColourModel::Evaluate(const Eigen::VectorXd& w) const {
  if (w.size() == 0 || rank() == 0) return mean;
  return mean + basis.leftCols(std::min<Eigen::Index>(w.size(), rank())).cast<double>() *
                    w.head(std::min<Eigen::Index>(w.size(), rank()));
}

Result<ColourModel> BuildColourModel(const ShapeSource& s, int colour_rank) {
  if (colour_rank < 0) return MakeError(ErrorCode::kInvalidArgument, "model: --colour-rank must be >= 0");
  ColourModel m;
  std::vector<Eigen::VectorXf> rows;
  std::vector<std::vector<int32_t>> valid;
  for (int n = 0; n < s.subjects(); ++n) {
    Eigen::VectorXf rgb;
    std::vector<int32_t> ok;
    FR_ASSIGN_OR_RETURN(bool has, s.Colour(n, &rgb, &ok));
    if (!has) continue;
    if (!rows.empty() && rgb.size() != rows[0].size()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("model: {}'s colours are for {} vertices, the others' {}", s.SubjectId(n),
                                   rgb.size() / 3, rows[0].size() / 3));
    }
    m.subjects.push_back(n);
    rows.push_back(std::move(rgb));
    valid.push_back(std::move(ok));
  }
  const int nc = static_cast<int>(rows.size());
  if (nc == 0) return m;
  const Eigen::Index n3 = rows[0].size(), nv = n3 / 3;
  // The mean over the subjects that have each vertex; then the missing entries imputed with it.
  m.mean = Eigen::VectorXd::Zero(n3);
  Eigen::VectorXi count = Eigen::VectorXi::Zero(nv);
  for (int j = 0; j < nc; ++j) {
    for (Eigen::Index v = 0; v < nv; ++v) {
      if (!valid[j][static_cast<size_t>(v)]) continue;
      ++count[v];
      for (int c = 0; c < 3; ++c) m.mean[3 * v + c] += rows[j][3 * v + c];
    }
  }
  for (Eigen::Index v = 0; v < nv; ++v) {
    if (count[v] == 0) {
      ++m.vertices_unseen;
      m.mean.segment<3>(3 * v).setConstant(128);
    } else {
      m.mean.segment<3>(3 * v) /= count[v];
    }
  }
  Eigen::MatrixXd X(nc, n3);
  for (int j = 0; j < nc; ++j) {
    for (Eigen::Index v = 0; v < nv; ++v) {
      for (int c = 0; c < 3; ++c) {
        const Eigen::Index i = 3 * v + c;
        X(j, i) = valid[j][static_cast<size_t>(v)] ? rows[j][i] - m.mean[i] : 0.0;
      }
    }
  }
  const Eigen::MatrixXd G = X * X.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(G);
  if (es.info() != Eigen::Success) return MakeError(ErrorCode::kInternal, "model: colour eigen-decomposition failed");
  const Eigen::VectorXd lambda = es.eigenvalues().reverse();
  int K = 0;
  while (K < std::min(colour_rank, nc - 1) && lambda[K] > 1e-12 * lambda[0] && lambda[K] > 0) ++K;
  m.basis.resize(n3, K);
  m.sd.resize(K);
  m.weights.resize(nc, K);
  for (int k = 0; k < K; ++k) {
    Eigen::VectorXd u = es.eigenvectors().col(nc - 1 - k);
    Eigen::Index big;
    u.cwiseAbs().maxCoeff(&big);
    if (u[big] < 0) u = -u;  // a fixed sign, as the identity factors
    m.sd[k] = std::sqrt(lambda[k] / (nc - 1));
    m.basis.col(k) = (X.transpose() * u * (m.sd[k] / std::sqrt(lambda[k]))).cast<float>();
    m.weights.col(k) = u * std::sqrt(static_cast<double>(nc - 1));
  }
  return m;
}

}  // namespace facerig::recon
