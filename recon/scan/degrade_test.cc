#include "recon/scan/degrade.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

namespace facerig::recon {
namespace {

Mesh Grid(int n, double size) {  // a flat n x n grid in the xy plane, normal +z
  Mesh m;
  m.V.resize(n * n, 3);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) m.V.row(j * n + i) << size * i / (n - 1) - size / 2, size * j / (n - 1) - size / 2, 0;
  m.F.resize(2 * (n - 1) * (n - 1), 3);
  int f = 0;
  for (int j = 0; j + 1 < n; ++j)
    for (int i = 0; i + 1 < n; ++i) {
      int a = j * n + i;
      m.F.row(f++) << a, a + 1, a + n;
      m.F.row(f++) << a + 1, a + n + 1, a + n;
    }
  return m;
}

TEST(Degrade, NoiseOutliersHolesAndCropAsAsked) {
  Mesh g = Grid(120, 200);  // 200 mm square, ~1.7 mm spacing
  DegradeOptions o;
  o.noise_sd_mm = 0.1;
  o.outlier_fraction = 0.01;
  o.holes.push_back({Eigen::Vector3d(30, 30, 0), 15});
  o.crop_planes = {Eigen::Vector4d(0, 1, 0, 60)};  // keep y >= -60
  std::vector<int> src, outl;
  Mesh d = Degrade(g, o, &src, &outl);
  ASSERT_TRUE(CheckMesh(d, "degraded").ok());
  double sum2 = 0;
  int n = 0;
  std::vector<bool> is_out(d.V.rows(), false);
  for (int i : outl) is_out[i] = true;
  for (int i = 0; i < d.V.rows(); ++i) {
    Eigen::Vector3d p = d.V.row(i), q = g.V.row(src[i]);
    EXPECT_GE(q.y(), -60 - 2);                          // cropped below the plane
    EXPECT_GT((q - Eigen::Vector3d(30, 30, 0)).norm(), 15 - 2);  // nothing left inside the hole
    EXPECT_NEAR((p - q).head<2>().norm(), 0, 1e-9);      // moved along the normal only
    if (!is_out[i]) {
      sum2 += p.z() * p.z();
      ++n;
    } else {
      EXPECT_GE(std::abs(p.z()), 1.5);
    }
  }
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.1, 0.01);
  EXPECT_NEAR(static_cast<double>(outl.size()) / d.V.rows(), 0.01, 0.004);
  EXPECT_LT(d.F.rows(), g.F.rows());
  // Deterministic for a seed.
  Mesh again = Degrade(g, o);
  EXPECT_EQ((again.V - d.V).cwiseAbs().maxCoeff(), 0);
}

TEST(Degrade, TypicalDefectsSitAroundTheFace) {
  Eigen::MatrixXd L = Eigen::MatrixXd::Zero(68, 3);
  L.row(8) << 0, -60, 80;
  L.row(0) << -70, 0, 20;
  L.row(16) << 70, 0, 20;
  DegradeOptions o = TypicalDefects(L, 3);
  ASSERT_EQ(o.holes.size(), 3u);
  EXPECT_LT(o.holes[0].center_mm.y(), -60);      // under the chin
  EXPECT_LT(o.holes[1].center_mm.x(), -70);      // beyond each jaw end: the ears
  EXPECT_GT(o.holes[2].center_mm.x(), 70);
  ASSERT_EQ(o.crop_planes.size(), 1u);
  EXPECT_NEAR(-o.crop_planes[0][3], -130, 1e-9);  // neck cut 70 mm below the chin
}

// The face scan's holes follow the head's pose: the same landmarks rotated give the same holes rotated.
TEST(Degrade, FaceScanHolesFollowThePose) {
  Eigen::MatrixXd L = Eigen::MatrixXd::Zero(68, 3);
  L.row(8) << 0, -60, 80;  // chin
  L.row(0) << -70, 0, 20;  // jaw ends
  L.row(16) << 70, 0, 20;
  L.row(19) << -20, 40, 80;  // brows (level with the chin: y is straight up)
  L.row(24) << 20, 40, 80;
  L.row(30) << 0, -5, 110;  // nose tip
  L.row(31) << -8, -15, 100;
  L.row(35) << 8, -15, 100;
  for (int k = 0; k < 6; ++k) {  // the eyes' six points each, at their centres
    L.row(36 + k) << -30, 20, 85;
    L.row(42 + k) << 30, 20, 85;
  }
  const DegradeOptions o = FaceScanDefects(L, 3);
  EXPECT_TRUE(o.crop_planes.empty());
  ASSERT_EQ(o.holes.size(), 4u);
  EXPECT_LT((o.holes[0].center_mm - Eigen::Vector3d(-8, -18, 97)).norm(), 1e-9);  // under and behind the wing
  EXPECT_LT((o.holes[2].center_mm - Eigen::Vector3d(-30, 20, 85)).norm(), 1e-9);  // the right eye's centre
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix() *
                            Eigen::AngleAxisd(-0.2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Vector3d t(5, -20, 30);
  Eigen::MatrixXd Lr = (L * R.transpose()).rowwise() + t.transpose();
  const DegradeOptions r = FaceScanDefects(Lr, 3);
  for (size_t h = 0; h < o.holes.size(); ++h) {
    EXPECT_LT((r.holes[h].center_mm - (R * o.holes[h].center_mm + t)).norm(), 1e-9);
  }
}

TEST(Degrade, FinsMakeEdgesNonManifold) {
  Mesh g = Grid(20, 40);
  Mesh f = AddNonManifoldFins(g, 3, 9);
  EXPECT_EQ(f.F.rows(), g.F.rows() + 6);
  EXPECT_EQ(f.V.rows(), g.V.rows() + 6);
  // Each fin's edge now has 4 faces (or 3 on the border): more than two.
  for (int k = 0; k < 3; ++k) {
    const int a = f.F(g.F.rows() + 2 * k, 0), b = f.F(g.F.rows() + 2 * k, 1);
    int faces = 0;
    for (int i = 0; i < f.F.rows(); ++i) {
      int hit = 0;
      for (int c = 0; c < 3; ++c) hit += f.F(i, c) == a || f.F(i, c) == b;
      faces += hit == 2;
    }
    EXPECT_GE(faces, 3) << k;
  }
}

}  // namespace
}  // namespace facerig::recon
