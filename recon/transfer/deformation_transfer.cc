#include "recon/transfer/deformation_transfer.h"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <fmt/format.h>

namespace facerig::recon {

struct DeformationTransfer::Impl {
  Eigen::MatrixXd source, target;
  Eigen::MatrixXi F;
  Eigen::VectorXd area;
  Eigen::Matrix<double, Eigen::Dynamic, 3> inv_source_frame;  // per triangle 3 rows: [e1 e2 n]^-1
  Eigen::SparseMatrix<double> G;                               // #2F by #n edge operator
  double eps = 0;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver;
};

DeformationTransfer::DeformationTransfer() : impl_(std::make_unique<Impl>()) {}
DeformationTransfer::DeformationTransfer(DeformationTransfer&&) noexcept = default;
DeformationTransfer& DeformationTransfer::operator=(DeformationTransfer&&) noexcept = default;
DeformationTransfer::~DeformationTransfer() = default;

namespace {
Eigen::Matrix3d Frame(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, int j) {
  Eigen::Vector3d a = V.row(F(j, 0)), b = V.row(F(j, 1)), c = V.row(F(j, 2));
  Eigen::Vector3d e1 = b - a, e2 = c - a, n = e1.cross(e2);
  double l = n.norm();
  Eigen::Matrix3d M;
  M.col(0) = e1;
  M.col(1) = e2;
  M.col(2) = l > 0 ? Eigen::Vector3d(n / std::sqrt(l)) : Eigen::Vector3d::Zero();
  return M;
}
}  // namespace

Result<DeformationTransfer> DeformationTransfer::Create(const Eigen::MatrixXd& S, const Eigen::MatrixXd& T,
                                                        const Eigen::MatrixXi& F, double anchor_weight) {
  const int n = static_cast<int>(S.rows());
  if (T.rows() != n || S.cols() != 3 || T.cols() != 3 || F.rows() == 0 || F.maxCoeff() >= n || F.minCoeff() < 0) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation transfer: meshes of different size or bad faces");
  }
  if (!S.allFinite() || !T.allFinite()) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation transfer: NaN or infinite vertex");
  }
  DeformationTransfer dt;
  Impl& m = *dt.impl_;
  m.source = S;
  m.target = T;
  m.F = F;
  const int nf = static_cast<int>(F.rows());
  m.area.resize(nf);
  m.inv_source_frame.resize(3 * nf, 3);
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(4 * nf);
  int degenerate = 0;
  for (int j = 0; j < nf; ++j) {
    Eigen::Matrix3d Ms = Frame(S, F, j);
    double det = Ms.determinant();
    if (std::abs(det) < 1e-12) {
      ++degenerate;
      m.inv_source_frame.middleRows(3 * j, 3).setZero();
      m.area[j] = 0;
    } else {
      m.inv_source_frame.middleRows(3 * j, 3) = Ms.inverse();
      Eigen::Vector3d a = T.row(F(j, 0)), b = T.row(F(j, 1)), c = T.row(F(j, 2));
      m.area[j] = 0.5 * (b - a).cross(c - a).norm();
    }
    trip.emplace_back(2 * j, F(j, 1), 1.0);
    trip.emplace_back(2 * j, F(j, 0), -1.0);
    trip.emplace_back(2 * j + 1, F(j, 2), 1.0);
    trip.emplace_back(2 * j + 1, F(j, 0), -1.0);
  }
  if (degenerate == nf) return MakeError(ErrorCode::kInvalidArgument, "deformation transfer: every triangle is degenerate");
  m.G.resize(2 * nf, n);
  m.G.setFromTriplets(trip.begin(), trip.end());
  Eigen::VectorXd w(2 * nf);
  for (int j = 0; j < nf; ++j) w[2 * j] = w[2 * j + 1] = m.area[j];
  m.eps = anchor_weight * m.area.mean();
  Eigen::SparseMatrix<double> I(n, n);
  I.setIdentity();
  Eigen::SparseMatrix<double> K = m.G.transpose() * w.asDiagonal() * m.G + m.eps * I;
  m.solver.compute(K);
  if (m.solver.info() != Eigen::Success) return MakeError(ErrorCode::kInternal, "deformation transfer: factorisation failed");
  return dt;
}

Result<Eigen::MatrixXd> DeformationTransfer::Transfer(const Eigen::MatrixXd& Sd) const {
  const Impl& m = *impl_;
  if (Sd.rows() != m.source.rows() || Sd.cols() != 3 || !Sd.allFinite()) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation transfer: deformed source has the wrong size or NaN");
  }
  const int nf = static_cast<int>(m.F.rows());
  Eigen::MatrixXd D(2 * nf, 3);  // desired target edges, area-weighted
  for (int j = 0; j < nf; ++j) {
    Eigen::Matrix3d Q = Frame(Sd, m.F, j) * m.inv_source_frame.middleRows(3 * j, 3);
    Eigen::Vector3d a = m.target.row(m.F(j, 0)), b = m.target.row(m.F(j, 1)), c = m.target.row(m.F(j, 2));
    D.row(2 * j) = m.area[j] * (Q * (b - a)).transpose();
    D.row(2 * j + 1) = m.area[j] * (Q * (c - a)).transpose();
  }
  Eigen::MatrixXd rhs = m.G.transpose() * D + m.eps * (m.target + Sd - m.source);
  Eigen::MatrixXd X = m.solver.solve(rhs);
  if (m.solver.info() != Eigen::Success || !X.allFinite()) {
    return MakeError(ErrorCode::kInternal, "deformation transfer: solve failed");
  }
  return X;
}

}  // namespace facerig::recon
