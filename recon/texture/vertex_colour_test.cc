#include "recon/texture/vertex_colour.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "recon/texture/texture.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

// A unit square of two triangles, UV = (x, y), plus a vertex on no triangle.
Mesh Square() {
  Mesh m;
  m.V.resize(5, 3);
  m.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 5, 5, 5;
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 0, 2, 3;
  m.UV.resize(4, 2);
  m.UV << 0.2, 0.3, 0.8, 0.3, 0.8, 0.7, 0.2, 0.7;
  m.FUV = m.F;
  return m;
}

// A map linear in the texel centres' (u, v): bilinear interpolation reproduces it exactly.
double R(double u, double v) { return 40 + 150 * u + 20 * v; }
double G(double u, double v) { return 10 + 30 * u + 200 * v; }

TEST(VertexColours, BilinearAtTheVertexUvWithValidTapsOnly) {
  const int S = 64;
  std::vector<uint8_t> rgb(S * S * 3);
  std::vector<char> valid(S * S, 1);
  std::vector<double> rf(S * S);
  for (int y = 0; y < S; ++y) {
    for (int x = 0; x < S; ++x) {
      const double u = (x + 0.5) / S, v = 1 - (y + 0.5) / S;
      const size_t i = static_cast<size_t>(y) * S + x;
      rgb[3 * i] = static_cast<uint8_t>(std::lround(R(u, v)));
      rgb[3 * i + 1] = static_cast<uint8_t>(std::lround(G(u, v)));
      rgb[3 * i + 2] = 7;
      rf[i] = rgb[3 * i];
    }
  }
  const Mesh m = Square();
  auto c = SampleVertexColours(m, rgb, valid, S);
  ASSERT_TRUE(c.ok()) << c.error().ToString();
  EXPECT_EQ(c->valid_count(), 4);  // vertex 4 is on no triangle
  EXPECT_EQ(c->valid[4], 0);
  for (int v = 0; v < 4; ++v) {
    const double u = m.UV(v, 0), w = m.UV(v, 1);
    // Stored values are rounded to integers: the interpolation of rounded taps is within 0.5.
    EXPECT_NEAR(c->rgb(v, 0), R(u, w), 0.5) << v;
    EXPECT_NEAR(c->rgb(v, 1), G(u, w), 0.5) << v;
    EXPECT_FLOAT_EQ(c->rgb(v, 2), 7.f);
  }
  // Invalid taps do not count: with the texels left of vertex 0's UV unseen, its colour is the
  // right-hand pair's (renormalised weights), and with all four unseen the vertex is invalid.
  const double fx = 0.2 * S - 0.5, fy = (1 - 0.3) * S - 0.5;
  const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
  const double ay = fy - y0;
  for (int dy = 0; dy < 2; ++dy) valid[static_cast<size_t>(y0 + dy) * S + x0] = 0;
  c = SampleVertexColours(m, rgb, valid, S);
  ASSERT_TRUE(c.ok());
  const double right =
      (1 - ay) * rf[static_cast<size_t>(y0) * S + x0 + 1] + ay * rf[static_cast<size_t>(y0 + 1) * S + x0 + 1];
  EXPECT_NEAR(c->rgb(0, 0), right, 1e-3);
  for (int dy = 0; dy < 2; ++dy) valid[static_cast<size_t>(y0 + dy) * S + x0 + 1] = 0;
  c = SampleVertexColours(m, rgb, valid, S);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->valid[0], 0);
  EXPECT_EQ(c->valid_count(), 3);
}

TEST(VertexColours, ReadsTheTextureStagesFilesAndNamesBadOnes) {
  const fs::path dir = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / "vertex_colour";
  fs::remove_all(dir);
  TextureMap t;
  t.size = 32;
  t.rgb.assign(32 * 32 * 3, 0);
  t.valid.assign(32 * 32, 0);
  t.views.assign(32 * 32, 0);
  for (int i = 0; i < 32 * 32; ++i) {
    if (i % 32 < 16) continue;  // the left half unseen (black)
    t.rgb[3 * i] = 200, t.rgb[3 * i + 1] = 100, t.rgb[3 * i + 2] = 50;
    t.views[i] = 3;
  }
  ASSERT_TRUE(WriteTexture(dir / "texture", t).ok());
  Mesh m = Square();
  auto c = ReadVertexColours(m, dir / "texture");
  ASSERT_TRUE(c.ok()) << c.error().ToString();
  EXPECT_EQ(c->valid[0], 0);  // u = 0.2: unseen
  EXPECT_EQ(c->valid[1], 1);  // u = 0.8
  EXPECT_FLOAT_EQ(c->rgb(1, 0), 200.f);
  EXPECT_FLOAT_EQ(c->rgb(2, 2), 50.f);
  // Not a PNG: the error names the file.
  ASSERT_TRUE(AtomicWriteFile(dir / "bad.png", "not a png").ok());
  auto bad = ReadVertexColours(m, dir / "bad");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().ToString().find("bad.png"), std::string::npos) << bad.error().ToString();
  // A views map of another size is refused, naming it.
  auto small = EncodePngGray16(std::vector<uint16_t>(16 * 16, 1), 16, 16);
  ASSERT_TRUE(AtomicWriteFile(dir / "texture_views.png", *small).ok());
  auto mismatched = ReadVertexColours(m, dir / "texture");
  ASSERT_FALSE(mismatched.ok());
  EXPECT_NE(mismatched.error().ToString().find("texture_views.png"), std::string::npos);
  // No UVs: refused.
  m.UV.resize(0, 2);
  EXPECT_FALSE(SampleVertexColours(m, t.rgb, std::vector<char>(32 * 32, 1), 32).ok());
}

}  // namespace
}  // namespace facerig::recon
