#include "recon/transfer/deformation_transfer.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>

namespace facerig::recon {

struct EdgePoisson::Impl {
  Eigen::MatrixXi F;
  Eigen::VectorXd area;
  Eigen::SparseMatrix<double> G;  // #2F by #n edge operator
  double eps = 0;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver;
};

EdgePoisson::EdgePoisson() : impl_(std::make_unique<Impl>()) {}
EdgePoisson::EdgePoisson(EdgePoisson&&) noexcept = default;
EdgePoisson& EdgePoisson::operator=(EdgePoisson&&) noexcept = default;
EdgePoisson::~EdgePoisson() = default;
const Eigen::VectorXd& EdgePoisson::areas() const { return impl_->area; }
const Eigen::MatrixXi& EdgePoisson::faces() const { return impl_->F; }

Result<EdgePoisson> EdgePoisson::Create(const Eigen::MatrixXd& rest, const Eigen::MatrixXi& F, double anchor_weight,
                                        const std::vector<char>& excluded) {
  const int n = static_cast<int>(rest.rows());
  if (rest.cols() != 3 || F.rows() == 0 || F.cols() != 3 || F.maxCoeff() >= n || F.minCoeff() < 0) {
    return MakeError(ErrorCode::kInvalidArgument, "edge solve: bad mesh (faces out of range or empty)");
  }
  if (!excluded.empty() && excluded.size() != static_cast<size_t>(F.rows())) {
    return MakeError(ErrorCode::kInvalidArgument, "edge solve: excluded mask of the wrong size");
  }
  if (!rest.allFinite()) return MakeError(ErrorCode::kInvalidArgument, "edge solve: NaN or infinite vertex");
  if (!(anchor_weight > 0)) return MakeError(ErrorCode::kInvalidArgument, "edge solve: anchor weight must be > 0");
  EdgePoisson ep;
  Impl& m = *ep.impl_;
  m.F = F;
  const int nf = static_cast<int>(F.rows());
  m.area.resize(nf);
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(4 * nf);
  for (int j = 0; j < nf; ++j) {
    Eigen::Vector3d a = rest.row(F(j, 0)), b = rest.row(F(j, 1)), c = rest.row(F(j, 2));
    m.area[j] = !excluded.empty() && excluded[j] ? 0.0 : 0.5 * (b - a).cross(c - a).norm();
    trip.emplace_back(2 * j, F(j, 1), 1.0);
    trip.emplace_back(2 * j, F(j, 0), -1.0);
    trip.emplace_back(2 * j + 1, F(j, 2), 1.0);
    trip.emplace_back(2 * j + 1, F(j, 0), -1.0);
  }
  if (!(m.area.maxCoeff() > 0))
    return MakeError(ErrorCode::kInvalidArgument, "edge solve: every triangle is degenerate");
  m.G.resize(2 * nf, n);
  m.G.setFromTriplets(trip.begin(), trip.end());
  Eigen::VectorXd w(2 * nf);
  for (int j = 0; j < nf; ++j) w[2 * j] = w[2 * j + 1] = m.area[j];
  m.eps = anchor_weight * m.area.mean();
  Eigen::SparseMatrix<double> I(n, n);
  I.setIdentity();
  Eigen::SparseMatrix<double> K = m.G.transpose() * w.asDiagonal() * m.G + m.eps * I;
  m.solver.compute(K);
  if (m.solver.info() != Eigen::Success) return MakeError(ErrorCode::kInternal, "edge solve: factorisation failed");
  return ep;
}

Eigen::MatrixXd EdgePoisson::Edges(const Eigen::MatrixXd& V) const { return impl_->G * V; }

Result<Eigen::MatrixXd> EdgePoisson::Solve(const Eigen::MatrixXd& T, const Eigen::MatrixXd& anchors) const {
  const Impl& m = *impl_;
  if (T.rows() != m.G.rows() || T.cols() != 3 || anchors.rows() != m.G.cols() || anchors.cols() != 3) {
    return MakeError(ErrorCode::kInvalidArgument, "edge solve: target edges or anchors of the wrong size");
  }
  Eigen::MatrixXd D(T.rows(), 3);
  for (Eigen::Index j = 0; j < static_cast<Eigen::Index>(m.area.size()); ++j) {
    D.row(2 * j) = m.area[j] * T.row(2 * j);
    D.row(2 * j + 1) = m.area[j] * T.row(2 * j + 1);
  }
  Eigen::MatrixXd rhs = m.G.transpose() * D + m.eps * anchors;
  Eigen::MatrixXd X = m.solver.solve(rhs);
  if (m.solver.info() != Eigen::Success || !X.allFinite())
    return MakeError(ErrorCode::kInternal, "edge solve: solve failed");
  return X;
}

struct DeformationTransfer::Impl {
  Eigen::MatrixXd source, target;
  Eigen::Matrix<double, Eigen::Dynamic, 3> inv_source_frame;  // per triangle 3 rows: [e1 e2 n]^-1
  EdgePoisson poisson;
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
  const int nf = static_cast<int>(F.rows());
  Eigen::Matrix<double, Eigen::Dynamic, 3> inv(3 * nf, 3);
  std::vector<char> excluded(nf, 0);
  int degenerate = 0;
  for (int j = 0; j < nf; ++j) {
    Eigen::Matrix3d Ms = Frame(S, F, j);
    if (std::abs(Ms.determinant()) < 1e-12) {
      ++degenerate;
      excluded[j] = 1;
      inv.middleRows(3 * j, 3).setZero();
    } else {
      inv.middleRows(3 * j, 3) = Ms.inverse();
    }
  }
  if (degenerate == nf)
    return MakeError(ErrorCode::kInvalidArgument, "deformation transfer: every triangle is degenerate");
  auto poisson = EdgePoisson::Create(T, F, anchor_weight, excluded);
  if (!poisson.ok()) return poisson.error().WithContext("deformation transfer");
  DeformationTransfer dt;
  Impl& m = *dt.impl_;
  m.source = S;
  m.target = T;
  m.inv_source_frame = std::move(inv);
  m.poisson = std::move(*poisson);
  return dt;
}

Result<Eigen::MatrixXd> DeformationTransfer::Transfer(const Eigen::MatrixXd& Sd) const {
  const Impl& m = *impl_;
  if (Sd.rows() != m.source.rows() || Sd.cols() != 3 || !Sd.allFinite()) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation transfer: deformed source has the wrong size or NaN");
  }
  const Eigen::MatrixXi& F = m.poisson.faces();
  const int nf = static_cast<int>(F.rows());
  Eigen::MatrixXd T(2 * nf, 3);  // desired target edges
  for (int j = 0; j < nf; ++j) {
    Eigen::Matrix3d Q = Frame(Sd, F, j) * m.inv_source_frame.middleRows(3 * j, 3);
    Eigen::Vector3d a = m.target.row(F(j, 0)), b = m.target.row(F(j, 1)), c = m.target.row(F(j, 2));
    T.row(2 * j) = (Q * (b - a)).transpose();
    T.row(2 * j + 1) = (Q * (c - a)).transpose();
  }
  auto X = m.poisson.Solve(T, m.target + Sd - m.source);
  if (!X.ok()) return X.error().WithContext("deformation transfer");
  return X;
}

}  // namespace facerig::recon
