#include "recon/register/model_fit.h"

#include <gtest/gtest.h>

#include <cmath>

#include "recon/geom/subdivide.h"
#include "recon/testing/skin_template.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() { return testing::SkinTemplate(3); }

// A scan that is the model itself at coefficients `c` (a subdivided copy, so that closest points are
// not the model's own vertices), moved by `cam_from_model`.
struct ModelScan {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
};
ModelScan MakeScan(const LinearShapeModel& model, const Eigen::VectorXd& c, const Similarity& pose) {
  ModelScan s;
  Mesh coarse{pose.Apply(model.Shape(c)), Tmpl().mesh.F, {}, {}};
  Mesh fine = SubdivideMidpoint(coarse, 1);
  s.V = fine.V;
  s.F = fine.F;
  return s;
}

LinearShapeModel WeakPrior() {
  LinearShapeModel m = IdentityModel(Tmpl(), 3);
  m.prior_sigma.setConstant(10);  // the data decide
  return m;
}

// Face-region rms distance of `X` (#n by 3 mm) to the scan.
double SurfaceRms(const Eigen::MatrixXd& X, const SurfaceIndex& scan) {
  double sq = 0;
  int n = 0;
  for (int i = 0; i < X.rows(); ++i) {
    if (!Tmpl().InFace(i)) continue;
    SurfacePoint p = scan.Closest(X.row(i).transpose(), 50);
    if (!p.found) continue;
    sq += (p.point - X.row(i).transpose()).squaredNorm();
    ++n;
  }
  return std::sqrt(sq / std::max(n, 1));
}

Eigen::MatrixXd NoLandmarks() { return Eigen::MatrixXd::Constant(68, 3, std::nan("")); }

// Truth outside the box [0, 1] in two modes: unbounded recovers it, bounded stops at the bounds and
// beats the unbounded answer clamped into the box.
TEST(ModelFit, BoundsHoldAndBeatClamping) {
  LinearShapeModel m = WeakPrior();
  Eigen::VectorXd truth(3);
  truth << -0.5, 0.6, 1.6;
  ModelScan s = MakeScan(m, truth, Similarity{});
  SurfaceIndex index(s.V, s.F);
  ModelFitOptions o;
  o.iterations = 10;
  auto free_fit = FitLinearModel(m, Tmpl(), index, Similarity{}, NoLandmarks(), Eigen::VectorXd::Zero(68), o);
  ASSERT_TRUE(free_fit.ok()) << free_fit.error().ToString();
  EXPECT_NEAR(free_fit->coefficients[0], -0.5, 0.03);
  EXPECT_NEAR(free_fit->coefficients[1], 0.6, 0.03);
  EXPECT_NEAR(free_fit->coefficients[2], 1.6, 0.03);
  m.lower = Eigen::VectorXd::Zero(3);
  m.upper = Eigen::VectorXd::Ones(3);
  auto boxed = FitLinearModel(m, Tmpl(), index, Similarity{}, NoLandmarks(), Eigen::VectorXd::Zero(68), o);
  ASSERT_TRUE(boxed.ok()) << boxed.error().ToString();
  std::printf("bounded fit: %.3f %.3f %.3f (truth -0.5 0.6 1.6)\n", boxed->coefficients[0], boxed->coefficients[1],
              boxed->coefficients[2]);
  EXPECT_EQ(boxed->coefficients[0], 0.0);
  EXPECT_EQ(boxed->coefficients[2], 1.0);
  // The modes overlap on the surface, so the free one takes up some of what the bounds stop: the
  // bounded optimum matches the scan better than the unbounded answer clamped into the box.
  Eigen::VectorXd clamped = free_fit->coefficients.cwiseMax(0.0).cwiseMin(1.0);
  const double rms_boxed = SurfaceRms(boxed->pose.Apply(m.Shape(boxed->coefficients)), index);
  const double rms_clamped = SurfaceRms(free_fit->pose.Apply(m.Shape(clamped)), index);
  std::printf("rms to the scan: bounded fit %.3f mm, clamped free fit %.3f mm\n", rms_boxed, rms_clamped);
  EXPECT_LT(rms_boxed, 0.9 * rms_clamped);
  // Inconsistent bounds are an error, not a silent fit.
  m.upper[1] = -1;
  EXPECT_FALSE(FitLinearModel(m, Tmpl(), index, Similarity{}, NoLandmarks(), Eigen::VectorXd::Zero(68), o).ok());
  m.upper.resize(2);
  EXPECT_FALSE(FitLinearModel(m, Tmpl(), index, Similarity{}, NoLandmarks(), Eigen::VectorXd::Zero(68), o).ok());
}

// A scan moved by 1.5 deg and 2 mm: the pose is found when it is fitted and kept when it is not.
TEST(ModelFit, PoseIsFittedOrHeld) {
  LinearShapeModel m = WeakPrior();
  Eigen::VectorXd truth(3);
  truth << 0.4, -0.3, 0.2;
  Similarity moved;
  moved.R = Eigen::AngleAxisd(1.5 * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  moved.t = Eigen::Vector3d(0, 2, -1);
  ModelScan s = MakeScan(m, truth, moved);
  SurfaceIndex index(s.V, s.F);
  ModelFitOptions o;
  auto fitted = FitLinearModel(m, Tmpl(), index, Similarity{}, NoLandmarks(), Eigen::VectorXd::Zero(68), o);
  ASSERT_TRUE(fitted.ok());
  EXPECT_LT((fitted->pose.R - moved.R).norm(), 2e-3);
  EXPECT_LT((fitted->pose.t - moved.t).norm(), 0.2);
  o.fit_pose = false;
  auto held = FitLinearModel(m, Tmpl(), index, Similarity{}, NoLandmarks(), Eigen::VectorXd::Zero(68), o);
  ASSERT_TRUE(held.ok());
  EXPECT_LT((held->pose.R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_LT(held->pose.t.norm(), 1e-9);
  o.head_neck_weight = -1;
  EXPECT_FALSE(o.Check().ok());
}

}  // namespace
}  // namespace facerig::recon
