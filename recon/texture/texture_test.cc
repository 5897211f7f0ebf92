#include "recon/texture/texture.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/config/config_reader.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/scene.h"
#include "recon/template/template.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

struct Views {
  std::unique_ptr<sim::Scene3d> scene;
  std::vector<Photo> photos;
  Mesh tu;
};

// Renders the frontal cameras of the sim rig (1/16 scale) for subject `seed`.
Views Render(uint64_t seed) {
  const auto& w = testing::World();
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, false);
  Views v;
  v.scene = std::make_unique<sim::Scene3d>(w.model, sim::MakeSubject(seed, 100), nullptr, sim::SceneOptions{2});
  auto cams = sim::MakeRigCameras(rig, sim::RigTarget(w.model));
  sim::RenderOptions ro;
  for (const auto& c : cams) {
    if (c.name[0] != 'F') continue;
    RigCamera s = c.Scaled(1.0 / 16);
    sim::Image8 img = v.scene->renderer().Render(s, ro);
    v.photos.push_back(Photo{s, img.width, img.height, img.rgb});
  }
  TemplateOptions to;
  to.identities = 0;
  to.expressions = false;
  auto t = LoadTemplate(to);
  v.tu = t->mesh;
  v.tu.V = v.scene->base_mm().topRows(t->num_vertices());
  return v;
}

TEST(Texture, MatchesTheTrueAlbedo) {
  Views v = Render(41);
  TextureOptions o;
  o.size = 512;
  Mesh occ{v.scene->dense().positions, v.scene->dense().triangles, {}, {}};
  auto t = ComputeTexture(v.tu, v.photos, o, &occ);
  ASSERT_TRUE(t.ok()) << t.error().ToString();
  // Chromaticity r / (r + g + b) of the texture (photos are gamma encoded: decoded first) against the
  // true albedo's: shading scales all channels alike, so this isolates where colour was taken from.
  std::vector<double> a, b;
  for (int y = 0; y < t->size; ++y) {
    for (int x = 0; x < t->size; ++x) {
      int i = y * t->size + x;
      if (!t->valid[i] || t->views[i] == 0) continue;
      double u = (x + 0.5) / t->size, vv = 1 - (y + 0.5) / t->size;
      Eigen::Vector3d alb = v.scene->albedo().At(u, vv);
      Eigen::Vector3d lin;
      for (int k = 0; k < 3; ++k) lin[k] = std::pow(t->rgb[3 * i + k] / 255.0, 2.2);
      if (lin.sum() <= 0 || alb.sum() <= 0) continue;
      a.push_back(lin[0] / lin.sum());
      b.push_back(alb[0] / alb.sum());
    }
  }
  ASSERT_GT(a.size(), 1000u);
  double ma = 0, mb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    ma += a[i] / a.size();
    mb += b[i] / b.size();
  }
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  double corr = sab / std::sqrt(saa * sbb);
  std::printf("texture: coverage %.3f of the layout, %zu texels seen, chromaticity correlation with albedo %.3f\n",
              t->coverage, a.size(), corr);
  EXPECT_GT(corr, 0.85);
  EXPECT_GT(t->coverage, 0.5);
  ASSERT_TRUE(WriteTexture(fs::path(FACERIG_BINARY_DIR) / "test-tmp/texture", *t).ok());
}

TEST(Texture, BadInputs) {
  Views v;
  TemplateOptions to;
  to.identities = 0;
  to.expressions = false;
  auto t = LoadTemplate(to);
  TextureOptions o;
  o.size = 64;
  EXPECT_FALSE(ComputeTexture(t->mesh, {}, o).ok());  // no photos
  Photo empty;
  EXPECT_FALSE(ComputeTexture(t->mesh, {empty}, o).ok());
  // A camera looking away from the head sees nothing.
  Photo away;
  away.width = away.height = 32;
  away.rgb.assign(32 * 32 * 3, 128);
  away.camera.fx = away.camera.fy = 40;
  away.camera.cx = away.camera.cy = 16;
  away.camera.t = Eigen::Vector3d(0, 0, -1000);  // the head is behind it
  auto r = ComputeTexture(t->mesh, {away}, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("no camera"), std::string::npos);
}

}  // namespace
}  // namespace facerig::recon
