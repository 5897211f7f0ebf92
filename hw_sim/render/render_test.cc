#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "common/image/srgb.h"
#include "hw_sim/render/render_source.h"
#include "common/camera/rig_io.h"

namespace facerig::sim {
namespace {
namespace fs = std::filesystem;

struct Fixture {
  Fixture() {
    auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
    rig = ReadRigSpec(*r, false);
    RenderSourceOptions o;
    o.ict_dir = DefaultIctDir();
    o.expressions_file = fs::path(FACERIG_SOURCE_DIR) / "config/expressions.json";
    o.image_scale = 1.0 / 32;
    o.levels = 1;
    o.truth_texture = 256;
    auto s = RenderSource::Create(rig, o);
    EXPECT_TRUE(s.ok()) << s.error().ToString();
    src = std::move(s).value();
  }
  RigSpec rig;
  std::unique_ptr<RenderSource> src;
};

Fixture& F() {
  static Fixture f;
  return f;
}

fs::path Dir(const std::string& name) {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp/render" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// Independent OpenCV projection from a params.json view (pixel centres at integers).
Eigen::Vector2d ProjectCv(const nlohmann::json& p, int view, const Eigen::Vector3d& X) {
  std::string v = std::to_string(view);
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) R(r, k) = p[v + "_Rt"][r][k];
    t[r] = p[v + "_Rt"][r][3];
  }
  Eigen::Vector3d xc = R * X + t;
  double x = xc.x() / xc.z(), y = xc.y() / xc.z(), r2 = x * x + y * y;
  const auto& d = p[v + "_distortion"];
  double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3], k3 = d[4];
  double rad = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
  double xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
  double yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  const auto& K = p[v + "_K"];
  return {K[0][0].get<double>() * xd + K[0][2].get<double>(), K[1][1].get<double>() * yd + K[1][2].get<double>()};
}

TEST(Render, CalibrationExportsRoundTrip) {
  fs::path d = Dir("export");
  const auto& cams = F().src->cameras();
  ASSERT_EQ(cams.size(), 68u);
  ASSERT_TRUE(WriteParamsJson(d / "params.json", cams).ok());
  ASSERT_TRUE(WriteColmapModel(d / "colmap", cams).ok());
  auto pj = ReadParamsJson(d / "params.json");
  auto cm = ReadColmapModel(d / "colmap");
  ASSERT_TRUE(pj.ok()) << pj.error().ToString();
  ASSERT_TRUE(cm.ok()) << cm.error().ToString();
  ASSERT_EQ(pj->size(), 68u);
  ASSERT_EQ(cm->size(), 68u);
  for (size_t i = 0; i < cams.size(); ++i) {
    for (const auto* c : {&(*pj)[i], &(*cm)[i]}) {
      EXPECT_EQ(c->serial, cams[i].serial);
      EXPECT_EQ(c->width, cams[i].width);
      EXPECT_NEAR(c->fx, cams[i].fx, 1e-9);
      EXPECT_NEAR(c->cx, cams[i].cx, 1e-9);
      EXPECT_NEAR(c->cy, cams[i].cy, 1e-9);
      EXPECT_NEAR(c->k1, cams[i].k1, 1e-12);
      EXPECT_NEAR(c->p2, cams[i].p2, 1e-12);
      EXPECT_NEAR((c->R - cams[i].R).norm(), 0, 1e-9);
      EXPECT_NEAR((c->t - cams[i].t).norm(), 0, 1e-7);
    }
  }
  // Serials match the rigd rig config.
  for (size_t i = 0; i < cams.size(); ++i) EXPECT_EQ(cams[i].serial, F().rig.cameras[i].serial);
}

TEST(Render, GroundTruthLandmarksReprojectWithinHalfAPixel) {
  auto scene = F().src->SceneFor({"SIM0042", "smile", 42});
  ASSERT_TRUE(scene.ok());
  fs::path d = Dir("truth");
  ASSERT_TRUE(F().src->WriteTruthFor({"SIM0042", "smile", 42}, d).ok());
  for (const char* f : {"mesh_base.obj", "mesh_dense.ply", "landmarks3d.json", "landmarks2d.json", "displacement.png",
                        "displacement.json", "albedo.png", "params.json", "colmap/cameras.txt", "truth.json",
                        "ICT-FaceKit-LICENSE.txt"}) {
    EXPECT_TRUE(fs::exists(d / f)) << f;
  }
  auto params = nlohmann::json::parse(*ReadFile(d / "params.json"));
  auto l3 = nlohmann::json::parse(*ReadFile(d / "landmarks3d.json"))["landmarks"];
  auto l2 = nlohmann::json::parse(*ReadFile(d / "landmarks2d.json"))["views"];
  int frontal_visible_min = 68;
  for (int v = 0; v < 68; ++v) {
    int visible = 0;
    for (int i = 0; i < 68; ++i) {
      const auto& p = l2[std::to_string(v)][i];
      if (!p[2].get<bool>()) continue;
      ++visible;
      Eigen::Vector3d X(l3[i][0], l3[i][1], l3[i][2]);
      Eigen::Vector2d cv = ProjectCv(params, v, X);
      // landmarks2d is in the corner convention (+0.5 from params.json's centre convention).
      EXPECT_LT((cv + Eigen::Vector2d(0.5, 0.5) - Eigen::Vector2d(p[0], p[1])).norm(), 0.5) << "view " << v << " lm " << i;
    }
    if (v < 30) frontal_visible_min = std::min(frontal_visible_min, visible);
    if (v == 14 || v == 15) {
      EXPECT_GE(visible, 60) << "central view " << v;
    }
  }
  EXPECT_GE(frontal_visible_min, 34);  // even the +-50 deg views see half of the landmarks
}

TEST(Render, SeedRendersByteIdenticallyWhateverTheThreads) {
  auto scene = F().src->SceneFor({"SIM0005", "neutral", 5});
  ASSERT_TRUE(scene.ok());
  const RigCamera& cam = F().src->cameras()[14];
  RenderOptions a = F().src->render_options(14), b = a;
  a.threads = 1;
  b.threads = 2;
  Image8 ia = (*scene)->renderer().Render(cam, a), ib = (*scene)->renderer().Render(cam, b);
  EXPECT_EQ(ia.rgb, ib.rgb);
  auto ja = CameraJpeg(ia, cam.model, cam.serial, "2026:01:01 00:00:00");
  auto jb = CameraJpeg(ib, cam.model, cam.serial, "2026:01:01 00:00:00");
  EXPECT_EQ(*ja, *jb);
  // The face is in the picture: a good share of pixels is not background.
  int lit = 0;
  for (size_t i = 0; i < ia.rgb.size(); i += 3) lit += ia.rgb[i] > 40;
  EXPECT_GT(lit, static_cast<int>(ia.rgb.size() / 3 / 10));
}

// Möller-Trumbore: distance along the ray, or -1.
double Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                 const Eigen::Vector3d& c) {
  Eigen::Vector3d e1 = b - a, e2 = c - a, p = d.cross(e2);
  double det = e1.dot(p);
  if (std::abs(det) < 1e-14) return -1;
  Eigen::Vector3d s = o - a;
  double u = s.dot(p) / det;
  if (u < 0 || u > 1) return -1;
  Eigen::Vector3d q = s.cross(e1);
  double v = d.dot(q) / det;
  if (v < 0 || u + v > 1) return -1;
  double t = e2.dot(q) / det;
  return t > 0 ? t : -1;
}

TEST(Render, ZBufferDepthEqualsRayMeshIntersection) {
  const IctModel& m = F().src->model();
  // The ICT generic neutral skin, no detail, seen by an undistorted frontal camera.
  Eigen::MatrixXd V = m.neutral * kMmPerCm;
  std::vector<int> tris = m.TrianglesInRange(0, IctRegions::kSkinEnd);
  Eigen::MatrixXi Fm(static_cast<int>(tris.size()), 3), FT(static_cast<int>(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) {
    Fm.row(static_cast<int>(i)) = m.triangles.row(tris[i]);
    FT.row(static_cast<int>(i)) = m.triangle_uvs.row(tris[i]);
  }
  RenderMesh mesh;
  mesh.Append(V, Fm, FT, m.uvs, Material::kSkin);
  Renderer r(&mesh, [](double, double) { return Eigen::Vector3d(0.5, 0.5, 0.5); });
  RigCamera cam = F().src->cameras()[14];
  cam.k1 = cam.k2 = cam.p1 = cam.p2 = cam.k3 = 0;
  DepthMap depth = r.Depth(cam);
  int checked = 0;
  for (int y = 3; y < cam.height; y += 9) {
    for (int x = 5; x < cam.width; x += 13) {
      double z = depth.At(x, y);
      if (!std::isfinite(z)) continue;
      Eigen::Vector3d o = cam.Center(), d = cam.PixelRay({x + 0.5, y + 0.5});
      double best = 1e18;
      for (int f = 0; f < Fm.rows(); ++f) {
        double t = Intersect(o, d, V.row(Fm(f, 0)), V.row(Fm(f, 1)), V.row(Fm(f, 2)));
        if (t > 0) best = std::min(best, t);
      }
      ASSERT_LT(best, 1e17) << x << "," << y;
      double z_ray = cam.ToCamera(o + best * d).z();
      EXPECT_NEAR(z, z_ray, 0.01) << "pixel " << x << "," << y;
      ++checked;
    }
  }
  EXPECT_GT(checked, 50);
}

TEST(Render, DisplacementMapHoldsTheFieldInItsDocumentedUnit) {
  fs::path d = Dir("disp");
  Scene sc{"SIM0003", "brow_raiser", 3};
  ASSERT_TRUE(F().src->WriteTruthFor(sc, d).ok());
  auto meta = nlohmann::json::parse(*ReadFile(d / "displacement.json"));
  int w, h, ch;
  auto px = DecodePng(*ReadFile(d / "displacement.png"), &w, &h, &ch);
  ASSERT_TRUE(px.ok());
  ASSERT_EQ(ch, 1);
  auto scene = F().src->SceneFor(sc);
  double off = meta["offset_mm"], scale = meta["scale_mm"];
  double lo = 1e9, hi = -1e9;
  for (int y = 0; y < h; y += 7) {
    for (int x = 0; x < w; x += 7) {
      double dmm = off + scale * (*px)[static_cast<size_t>(y) * w + x];
      double truth = (*scene)->detail().TotalMm((x + 0.5) / w, 1 - (y + 0.5) / h, (*scene)->weights());
      EXPECT_NEAR(dmm, truth, scale);
      lo = std::min(lo, dmm);
      hi = std::max(hi, dmm);
    }
  }
  EXPECT_GE(lo, kTotalMinMm);
  EXPECT_LE(hi, kTotalMaxMm);
  EXPECT_LT(lo, -0.1);  // forehead lines of brow_raiser are in the map
}

}  // namespace
}  // namespace facerig::sim

namespace facerig::sim {
namespace {

TEST(Render, SubjectMotionMakesLateExposuresDiffer) {
  RenderSourceOptions o;
  o.ict_dir = DefaultIctDir();
  o.expressions_file = fs::path(FACERIG_SOURCE_DIR) / "config/expressions.json";
  o.image_scale = 1.0 / 32;
  o.levels = 1;
  o.motion_mm_per_s = 100;  // a restless subject: 1 mm per 10 ms
  auto moving = RenderSource::Create(F().rig, o);
  ASSERT_TRUE(moving.ok());
  Shot shot;
  shot.camera = 14;
  shot.serial = F().rig.cameras[14].serial;
  shot.model = "Canon EOS 5DS R";
  shot.scene = {"SIM0009", "neutral", 9};
  shot.exposure_ns = 1'000'000'000;
  auto a = (*moving)->Capture(shot);
  auto still = F().src->Capture(shot);
  shot.exposure_ns += 20'000'000;  // 20 ms later: the head moved 2 mm
  auto b = (*moving)->Capture(shot);
  ASSERT_TRUE(a.ok() && b.ok() && still.ok());
  EXPECT_EQ(*a, *still);  // at the scene's first exposure nothing has moved yet
  EXPECT_NE(*a, *b);
}

// A 100 mm square facing camera F14 at the rig's aim point, u along the camera's x axis (1 per 100 mm),
// lit by one head along the centre pixel's view ray, no ambient light.
struct PlaneScene {
  RenderMesh mesh;
  RigCamera cam;
  Lighting light;
  Eigen::Vector3d centre;
  PlaneScene() {
    cam = F().src->cameras()[14];
    cam.k1 = cam.k2 = cam.p1 = cam.p2 = cam.k3 = 0;
    centre = RigTarget(F().src->model());
    const Eigen::Vector3d n = (cam.Center() - centre).normalized();
    const Eigen::Vector3d x = cam.R.row(0).transpose(), y = n.cross(x).normalized();
    Eigen::MatrixXd V(4, 3), UV(4, 2);
    Eigen::MatrixXi Fc(2, 3);
    int k = 0;
    for (int j : {-1, 1}) {
      for (int i : {-1, 1}) {
        V.row(k) = (centre + 50.0 * i * x + 50.0 * j * y).transpose();
        UV.row(k++) = Eigen::RowVector2d(0.5 + 0.5 * i, 0.5 + 0.5 * j);
      }
    }
    Fc << 0, 1, 3, 0, 3, 2;
    mesh.Append(V, Fc, Fc, UV, Material::kSkin);
    light.ambient = 0;
    light.lights = {{n, 1.0}};
  }
  // Linear value of the centre pixel's green channel.
  double Centre(const SkinFn& skin, const RenderOptions& o) const {
    Renderer r(&mesh, skin, light);
    Image8 img = r.Render(cam, o);
    Eigen::Vector2d px;
    double z;
    cam.Project(centre, &px, &z);
    const uint8_t v = img.rgb[(static_cast<size_t>(px.y()) * img.width + static_cast<size_t>(px.x())) * 3 + 1];
    return SrgbToLinear(v / 255.0);
  }
};

// One 8-bit step of the sRGB curve near the linear value x, in linear units: the rounding bound.
double Step(double x) { return SrgbToLinear(LinearToSrgb(x) + 1 / 255.0) - x; }

TEST(Render, DetailGradientTiltsTheShadingNormalAsDerived) {
  PlaneScene p;
  RenderOptions o;
  o.noise_sigma = 0;
  // dd/du = 100 tan(30 deg) mm per UV unit over 100 mm per UV unit: a 30 deg slope, so the normal
  // tilts by 30 deg from the light: 0.5 cos 30 deg.
  const double g = 100 * std::tan(30 * 3.141592653589793 / 180);
  SkinFn tilted = [g](double, double, double) {
    SkinSample s;
    s.albedo = Eigen::Vector3d::Constant(0.5);
    s.detail_gradient = {g, 0};
    return s;
  };
  // Without shading normals, the gradient is not used (the geometry is the detail).
  EXPECT_NEAR(p.Centre(tilted, o), 0.5, Step(0.5));
  p.mesh.shading_normals = p.mesh.normals;
  const double want = 0.5 * std::cos(30 * 3.141592653589793 / 180);
  EXPECT_NEAR(p.Centre(tilted, o), want, Step(want));
}

TEST(Render, SpecularLobeAtNormalIncidenceIsAsDerived) {
  PlaneScene p;
  RenderOptions o;
  o.noise_sigma = 0;
  SkinFn shiny = [](double, double, double) {
    SkinSample s;
    s.albedo = Eigen::Vector3d::Constant(0.3);
    s.specular = 0.2;
    s.roughness = 0.35;
    return s;
  };
  // Light, view and normal aligned: F / F0 = 1, n.h = n.l = 1, e = 2 / m^2 - 2, lobe (e + 8) / (8 pi).
  const double e = 2 / (0.35 * 0.35) - 2;
  const double want = 0.3 + 0.2 * (e + 8) / (8 * 3.141592653589793);
  EXPECT_NEAR(p.Centre(shiny, o), want, Step(want));
  o.specular = false;
  EXPECT_NEAR(p.Centre(shiny, o), 0.3, Step(0.3));
}

TEST(Render, ExposureAndWhiteBalanceScaleTheLinearImage) {
  PlaneScene p;
  SkinFn grey = [](double, double, double) {
    SkinSample s;
    s.albedo = Eigen::Vector3d::Constant(0.4);
    return s;
  };
  RenderOptions o;
  o.noise_sigma = 0;
  o.exposure = 1.3;
  o.white_balance = {1.1, 0.95, 0.9};
  EXPECT_NEAR(p.Centre(grey, o), 0.4 * 1.3 * 0.95, Step(0.4 * 1.3 * 0.95));
}

// Within one body model, log2 exposure is body_ev ~ N(0, body_ev_sd); pooled over the rig's models
// the sample variance s^2 has (n - k) s^2 / sd^2 ~ chi^2 with n - k degrees of freedom (n bodies,
// k models). Bounds: that chi^2's mean +- 4 sd (sqrt(2 (n - k))), P(outside) < 1e-4.
TEST(Photometry, BodiesSpreadAsTheModelSays) {
  const PhotometryOptions ph;
  std::map<std::string, std::vector<double>> ev;
  for (const RigCamera& c : F().src->cameras()) ev[c.model].push_back(std::log2(MakeBodyPhotometry(c.model, c.index, 1, ph).exposure));
  double ss = 0;
  int n = 0, k = 0;
  for (const auto& [model, v] : ev) {
    double m = 0;
    for (double x : v) m += x / v.size();
    for (double x : v) ss += (x - m) * (x - m);
    n += static_cast<int>(v.size());
    ++k;
    // The model's own offset is within its range.
    EXPECT_GT(m, ph.model_ev_min - 4 * ph.body_ev_sd / std::sqrt(v.size())) << model;
    EXPECT_LT(m, ph.model_ev_max + 4 * ph.body_ev_sd / std::sqrt(v.size())) << model;
  }
  const double df = n - k, chi2 = ss / (ph.body_ev_sd * ph.body_ev_sd);
  EXPECT_GT(chi2, df - 4 * std::sqrt(2 * df));
  EXPECT_LT(chi2, df + 4 * std::sqrt(2 * df));
  // Flicker: 4000 shots of one body, sd within 4 sd of its sampling distribution (sd / sqrt(2 n)).
  double s2 = 0;
  const int shots = 4000;
  for (int i = 0; i < shots; ++i) s2 += std::pow(std::log2(ShotFlicker(1, 3, static_cast<uint64_t>(i), ph)), 2) / shots;
  EXPECT_NEAR(std::sqrt(s2), ph.flicker_ev_sd, 4 * ph.flicker_ev_sd / std::sqrt(2.0 * shots));
  // The identical rig is identical.
  const BodyPhotometry same = MakeBodyPhotometry("Canon EOS 5DS R", 0, 1, PhotometryOptions::Identical());
  EXPECT_EQ(same.exposure, 1.0);
  EXPECT_EQ(same.white_balance, Eigen::Vector3d::Ones());
}

}  // namespace
}  // namespace facerig::sim
