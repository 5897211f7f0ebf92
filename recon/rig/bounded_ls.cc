#include "recon/rig/bounded_ls.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <Eigen/Cholesky>

namespace facerig::recon {

namespace {
class QuadraticCost final : public ceres::CostFunction {
 public:
  QuadraticCost(Eigen::MatrixXd Lt, Eigen::VectorXd c) : Lt_(std::move(Lt)), c_(std::move(c)) {
    set_num_residuals(static_cast<int>(c_.size()));
    mutable_parameter_block_sizes()->push_back(static_cast<int32_t>(c_.size()));
  }
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    const Eigen::Index n = c_.size();
    Eigen::Map<const Eigen::VectorXd> x(p[0], n);
    Eigen::Map<Eigen::VectorXd>(r, n) = Lt_ * x - c_;
    if (J && J[0]) {
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> jac(J[0], n, n);
      jac = Lt_;
    }
    return true;
  }

 private:
  Eigen::MatrixXd Lt_;
  Eigen::VectorXd c_;
};
}  // namespace

Result<Eigen::VectorXd> SolveBoundedQuadratic(const Eigen::MatrixXd& H, const Eigen::VectorXd& g,
                                              const Eigen::VectorXd& x0, double lo, double hi) {
  const Eigen::Index n = g.size();
  if (H.rows() != n || H.cols() != n || x0.size() != n || !(lo < hi)) {
    return MakeError(ErrorCode::kInvalidArgument, "bounded least squares: sizes or bounds do not match");
  }
  Eigen::LLT<Eigen::MatrixXd> llt(H);
  if (llt.info() != Eigen::Success) {
    return MakeError(ErrorCode::kInvalidArgument, "bounded least squares: the matrix is not positive definite");
  }
  const Eigen::MatrixXd L = llt.matrixL();
  Eigen::VectorXd c = L.triangularView<Eigen::Lower>().solve(g);
  Eigen::VectorXd x = x0.cwiseMax(lo).cwiseMin(hi);
  ceres::Problem problem;
  problem.AddResidualBlock(new QuadraticCost(L.transpose(), c), nullptr, x.data());
  for (Eigen::Index i = 0; i < n; ++i) {
    problem.SetParameterLowerBound(x.data(), static_cast<int>(i), lo);
    problem.SetParameterUpperBound(x.data(), static_cast<int>(i), hi);
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = 100;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-10;
  so.logging_type = ceres::SILENT;
  so.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  if (!summary.IsSolutionUsable()) {
    return MakeError(ErrorCode::kInternal, fmt::format("bounded least squares failed: {}", summary.message));
  }
  return x;
}

}  // namespace facerig::recon
