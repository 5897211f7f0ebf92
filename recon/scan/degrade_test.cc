#include "recon/scan/degrade.h"

#include <gtest/gtest.h>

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
  o.crop_plane = Eigen::Vector4d(0, 1, 0, 60);  // keep y >= -60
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
  ASSERT_TRUE(o.crop_plane.has_value());
  EXPECT_NEAR(-(*o.crop_plane)[3], -130, 1e-9);  // neck cut 70 mm below the chin
}

}  // namespace
}  // namespace facerig::recon
