#include "recon/scan/degrade.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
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

TEST(Degrade, CapBridgesAWellNoCameraSeesInto) {
  // A 40 mm grid (1 mm spacing) with a well 10 mm deep and 3 mm across at its centre, photographed by
  // two cameras 45 degrees to either side, 1 m away: neither sees the well's floor (its walls hide it
  // beyond atan(1.5 / 10) = 8.5 degrees), both see the plane. The cap moves the floor up to the rim (a
  // membrane over a 3 mm opening sags a fraction of a mm) and leaves every seen vertex where it was.
  Mesh m = Grid(41, 40);
  std::vector<int> floor;
  for (int v = 0; v < m.V.rows(); ++v) {
    if (m.V.row(v).head<2>().norm() < 1.6) {
      m.V(v, 2) = -10;
      floor.push_back(v);
    }
  }
  ASSERT_EQ(floor.size(), 9u);  // the 3 x 3 vertices within 1.6 mm of the centre
  Viewpoints cams;
  cams.centres_mm = {{707, 0, 707}, {-707, 0, 707}};
  std::vector<int> capped;
  auto c = CapUnseen(m, cams, {}, &capped);
  ASSERT_TRUE(c.ok()) << c.error().ToString();
  for (int v : floor) {
    EXPECT_NE(std::find(capped.begin(), capped.end(), v), capped.end()) << v;
    EXPECT_GT(c->V(v, 2), -1.0) << v;
  }
  for (int v = 0; v < m.V.rows(); ++v) {
    if (std::find(capped.begin(), capped.end(), v) == capped.end()) {
      EXPECT_EQ(c->V.row(v), m.V.row(v)) << v;
    }
  }
  // Off (min_views 0): nothing moves.
  ObservabilityOptions off;
  off.min_views = 0;
  c = CapUnseen(m, cams, off, &capped);
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(capped.empty());
  EXPECT_EQ(c->V, m.V);
}

}  // namespace
}  // namespace facerig::recon
