#include "recon/uvmap/uv_raster.h"

#include <gtest/gtest.h>

namespace facerig::recon {
namespace {

// A 100 x 50 mm rectangle whose UVs cover the left half of the map.
Mesh Rect() {
  Mesh m;
  m.V.resize(4, 3);
  m.V << 0, 0, 0, 100, 0, 0, 100, 50, 0, 0, 50, 0;
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 0, 2, 3;
  m.UV.resize(4, 2);
  m.UV << 0, 0, 0.5, 0, 0.5, 1, 0, 1;
  m.FUV = m.F;
  return m;
}

TEST(UvRaster, CoversTheLayoutAndInterpolates) {
  Mesh m = Rect();
  UvRaster r = RasterizeUv(m, 64);
  EXPECT_EQ(r.covered, 32 * 64);  // every texel centre of the left half, once
  // Texel (x = 16, y = 0) is at u = 16.5/64, v = 1 - 0.5/64: x = 100 * u / 0.5, y = 50 * v.
  int i = r.Index(16, 0);
  ASSERT_GE(r.tri[i], 0);
  Eigen::Vector3d p = r.Position(i, m.V, m.F);
  EXPECT_NEAR(p.x(), 100 * (16.5 / 64) / 0.5, 1e-4);
  EXPECT_NEAR(p.y(), 50 * (1 - 0.5 / 64), 1e-4);
  EXPECT_EQ(r.tri[r.Index(40, 10)], -1);
  std::vector<char> half(2, 0);
  half[0] = 1;
  EXPECT_LT(RasterizeUv(m, 64, half).covered, r.covered);
  EXPECT_EQ(RasterizeUv(Mesh{m.V, m.F, {}, {}}, 64).covered, 0);  // no UVs, nothing drawn
}

TEST(UvRaster, FillAndSample) {
  const int n = 8;
  std::vector<float> v(n * n, 0.f);
  std::vector<char> ok(n * n, 0);
  for (int x = 0; x < n; ++x) {
    v[x] = 2.f;  // top row valid
    ok[x] = 1;
  }
  int filled = FillFromNeighbours(n, &v, &ok, {}, 3);
  EXPECT_EQ(filled, 3 * n);  // three rows, one per pass
  EXPECT_FLOAT_EQ(v[3 * n + 4], 2.f);
  EXPECT_FALSE(ok[4 * n]);
  // Bilinear at a texel centre returns the texel.
  std::vector<float> g(n * n);
  for (int i = 0; i < n * n; ++i) g[i] = static_cast<float>(i);
  EXPECT_NEAR(SampleBilinear(g, n, 2.5 / n, 1 - 3.5 / n), 3 * n + 2, 1e-9);
  EXPECT_NEAR(SampleBilinear(g, n, 3.0 / n, 1 - 3.5 / n), 3 * n + 2.5, 1e-9);
}

}  // namespace
}  // namespace facerig::recon
