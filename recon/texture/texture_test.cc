#include "recon/texture/texture.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/config/config_reader.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/rig/photometry.h"
#include "common/image/srgb.h"
#include "hw_sim/render/scene.h"
#include "recon/template/template.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

struct Views {
  std::unique_ptr<sim::Scene3d> scene;
  std::vector<Photo> photos;
  std::vector<Eigen::Vector3d> true_gain;  // per photo: exposure x white balance, linear
  Mesh tu;
};

// Renders the frontal cameras of the sim rig (1/16 scale) for subject `seed`, each body with the
// sim's default photometric differences (hw_sim/rig/photometry.h) and a shot's flicker.
Views Render(uint64_t seed, bool specular = true) {
  const auto& w = testing::World();
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, false);
  Views v;
  v.scene = std::make_unique<sim::Scene3d>(w.model, sim::MakeSubject(seed, 100), nullptr, sim::SceneOptions{2});
  auto cams = sim::MakeRigCameras(rig, sim::RigTarget(w.model));
  const sim::PhotometryOptions ph;
  for (const auto& c : cams) {
    if (c.name[0] != 'F') continue;
    RigCamera s = c.Scaled(1.0 / 16);
    sim::BodyPhotometry body = sim::MakeBodyPhotometry(c.model, c.index, seed, ph);
    sim::RenderOptions ro;
    ro.exposure = body.exposure * sim::ShotFlicker(seed, c.index, 1, ph);
    ro.white_balance = body.white_balance;
    ro.specular = specular;
    sim::Image8 img = v.scene->renderer().Render(s, ro);
    v.photos.push_back(Photo{s, img.width, img.height, img.rgb});
    v.true_gain.push_back(ro.exposure * ro.white_balance);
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

// Each body's gain is recovered up to the common factor (the gauge): e_ck = log(g_est / g_true),
// centred over the cameras.
//  - On diffuse-only photos (the estimator's model, header): |e_ck| < 1 %, the bar because it is
//    about the smallest brightness step a viewer sees (Weber fraction of luminance, ~1-2 %): a seam
//    under it is invisible.
//  - On the sim's skin with its specular lobe, the highlights move the medians: the 1 % bar holds
//    for the rms over the cameras (asserted), NOT for every camera (worst 1.1 / 1.5 / 2.2 % in
//    R / G / B on this subject, printed).
// The bodies differ by several times the bar, which the test checks too so that it cannot pass on
// identical bodies.
TEST(Texture, RecoversEachBodysGain) {
  Views v = Render(43);
  Views d = Render(43, /*specular=*/false);
  TextureOptions o;
  o.size = 512;
  Mesh occ{v.scene->dense().positions, v.scene->dense().triangles, {}, {}};
  auto t = ComputeTexture(v.tu, v.photos, o, &occ);
  auto td = ComputeTexture(d.tu, d.photos, o, &occ);
  ASSERT_TRUE(t.ok()) << t.error().ToString();
  ASSERT_TRUE(td.ok()) << td.error().ToString();
  ASSERT_EQ(t->camera_gain.size(), v.photos.size());
  auto centre = [](std::vector<double>* x) {
    double m = 0;
    for (double e : *x) m += e / x->size();
    double worst = 0;
    for (double& e : *x) worst = std::max(worst, std::abs(e -= m));
    return worst;
  };
  for (int ch = 0; ch < 3; ++ch) {
    for (const auto* tex : {&*td, &*t}) {
      const bool diffuse = tex == &*td;
      std::vector<double> err, truth;
      std::vector<size_t> cam;
      for (size_t c = 0; c < v.photos.size(); ++c) {
        if (tex->gain_samples[c] < o.min_gain_samples) continue;
        err.push_back(std::log(tex->camera_gain[c][ch]) - std::log(v.true_gain[c][ch]));
        truth.push_back(std::log(v.true_gain[c][ch]));
        cam.push_back(c);
      }
      ASSERT_GE(err.size(), v.photos.size() * 3 / 4) << "cameras with too few shared texels";
      const double worst_err = centre(&err), worst_spread = centre(&truth);
      double rms_err = 0, rms_truth = 0;
      for (size_t k = 0; k < err.size(); ++k) {
        rms_err += err[k] * err[k] / err.size();
        rms_truth += truth[k] * truth[k] / err.size();
        if (diffuse) {
          EXPECT_LT(std::abs(err[k]), 0.01) << "channel " << ch << ", camera " << v.photos[cam[k]].camera.name;
        }
      }
      rms_err = std::sqrt(rms_err);
      rms_truth = std::sqrt(rms_truth);
      EXPECT_LT(rms_err, 0.01) << "channel " << ch;
      std::printf("%s photos, channel %d: %zu cameras, true gains within +-%.1f %% (rms %.1f %%), estimate off by at "
                  "most %.2f %% (rms %.2f %%)\n",
                  diffuse ? "diffuse " : "specular", ch, err.size(), 100 * worst_spread, 100 * rms_truth,
                  100 * worst_err, 100 * rms_err);
      EXPECT_GT(worst_spread, 0.05) << "the rig's bodies should differ (photometry.h)";
    }
  }
  // Without it the gains are left as they are.
  o.exposure_compensation = false;
  auto raw = ComputeTexture(v.tu, v.photos, o, &occ);
  ASSERT_TRUE(raw.ok());
  for (const auto& g : raw->camera_gain) EXPECT_EQ(g, Eigen::Vector3d::Ones());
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
