// CheckCameras (camera_check.h) on the rig's design cameras at 1/16 and points on the calibration
// target's sphere (config/rig.json), observed with Gaussian pixel noise of sd 0.15 px per axis (the
// order of the real calibration's median reprojection error, 0.18 px at 1/16, which includes it).
// The previous calibration is the design; in the later capture one camera is shifted 3 mm and one
// turned 0.3 deg (issue #15's displacements): exactly those two are named, and the refitted movement
// agrees with the true one within 4 of its own standard deviations (a normal tail of 6e-5).
#include "recon/calib/camera_check.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <random>

#include "common/config/config_reader.h"
#include "common/rig/rig_spec.h"
#include "recon/calib/rig_calibration.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

struct Scene {
  std::vector<RigCamera> design;  // 1/16
  Eigen::Vector3d aim;
  double radius_mm = 0;
};

Scene MakeScene() {
  Scene s;
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  EXPECT_TRUE(r.ok());
  RigSpec rig = ReadRigSpec(*r, false);
  auto d = DesignCameras(rig);
  EXPECT_TRUE(d.ok());
  for (const auto& c : *d) s.design.push_back(c.Scaled(1.0 / 16));
  // The point nearest the optical axes.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto& c : s.design) {
    const Eigen::Vector3d z = c.R.row(2).transpose();
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - z * z.transpose();
    A += P;
    b += P * c.Center();
  }
  s.aim = A.ldlt().solve(b);
  s.radius_mm = rig.calibration_target.radius_mm;
  return s;
}

// Tracks of `n` points on the sphere as `truth` sees them (front-facing, inside the image), noise sd px.
std::vector<Track> Observe(const Scene& s, const std::vector<RigCamera>& truth, int n, double sd, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  std::vector<Track> tracks;
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d u(g(rng), g(rng), g(rng));
    u.normalize();
    const Eigen::Vector3d X = s.aim + s.radius_mm * u;
    Track t;
    for (size_t c = 0; c < truth.size(); ++c) {
      const RigCamera& cam = truth[c];
      if (u.dot((cam.Center() - X).normalized()) < 0.3) continue;
      Eigen::Vector2d px;
      if (!cam.Project(X, &px) || px.x() < 0 || px.y() < 0 || px.x() > cam.width || px.y() > cam.height) continue;
      t.push_back({static_cast<int>(c), px + sd * Eigen::Vector2d(g(rng), g(rng))});
    }
    if (t.size() >= 2) tracks.push_back(t);
  }
  return tracks;
}

int IndexOf(const Scene& s, const std::string& name) {
  for (size_t i = 0; i < s.design.size(); ++i)
    if (s.design[i].name == name) return static_cast<int>(i);
  ADD_FAILURE() << name;
  return 0;
}

TEST(CameraCheck, NamesTheShiftedAndTheTurnedCameraAndNoOther) {
  const Scene s = MakeScene();
  ASSERT_EQ(s.design.size(), 68u);
  std::vector<RigCamera> truth = s.design;
  const int shifted = IndexOf(s, "F07"), turned = IndexOf(s, "S12");
  {
    RigCamera& c = truth[shifted];
    const Eigen::Vector3d C = c.Center() + Eigen::Vector3d(3, 0, 0);
    c.t = -c.R * C;
  }
  {
    RigCamera& c = truth[turned];
    const Eigen::Vector3d C = c.Center();
    c.R = Eigen::AngleAxisd(0.3 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix() * c.R;  // about its y
    c.t = -c.R * C;
  }
  auto checks = CheckCameras(s.design, Observe(s, truth, 6000, 0.15, 7), CameraCheckOptions{});
  ASSERT_TRUE(checks.ok()) << checks.error().ToString();
  ASSERT_EQ(checks->size(), 68u);
  std::vector<std::string> named;
  double worst_still_mm = 0, worst_still_deg = 0;
  for (const auto& c : *checks) {
    EXPECT_GE(c.points, 20) << s.design[c.camera].name;
    if (c.moved) named.push_back(s.design[c.camera].name);
    if (c.camera != shifted && c.camera != turned) {
      worst_still_mm = std::max(worst_still_mm, c.moved_mm);
      worst_still_deg = std::max(worst_still_deg, c.moved_deg);
      EXPECT_LT(c.residual_px, 0.5) << s.design[c.camera].name;
    }
  }
  std::fprintf(stderr, "unmoved cameras: worst refitted movement %.3f mm, %.4f deg\n", worst_still_mm, worst_still_deg);
  EXPECT_EQ(named, (std::vector<std::string>{"F07", "S12"}));
  const CameraCheck& a = (*checks)[shifted];
  const CameraCheck& b = (*checks)[turned];
  std::fprintf(stderr, "F07: %.3f +- %.3f mm, %.4f deg, residual %.2f px; S12: %.3f mm, %.4f +- %.4f deg, %.2f px\n",
               a.moved_mm, a.moved_sd_mm, a.moved_deg, a.residual_px, b.moved_mm, b.moved_deg, b.moved_sd_deg,
               b.residual_px);
  EXPECT_NEAR(a.moved_mm, 3.0, 4 * a.moved_sd_mm);
  EXPECT_NEAR(b.moved_deg, 0.3, 4 * b.moved_sd_deg);
  EXPECT_LT(a.refit_px, 0.3);  // the refitted pose explains its photos again (noise: median 1.18 sd)
}

TEST(CameraCheck, AnUnmovedRigNamesNoCamera) {
  const Scene s = MakeScene();
  auto checks = CheckCameras(s.design, Observe(s, s.design, 6000, 0.15, 8), CameraCheckOptions{});
  ASSERT_TRUE(checks.ok());
  for (const auto& c : *checks) EXPECT_FALSE(c.moved) << s.design[c.camera].name << " " << c.moved_mm << " mm";
}

TEST(CameraCheck, RejectsBadInput) {
  const Scene s = MakeScene();
  std::vector<Track> bad = {{{0, {1, 1}}, {99, {2, 2}}}};
  auto r = CheckCameras(s.design, bad, CameraCheckOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("camera 99"), std::string::npos) << r.error().ToString();
  CameraCheckOptions o;
  o.moved_mm = 0;
  auto r2 = CheckCameras(s.design, {}, o);
  ASSERT_FALSE(r2.ok());
  EXPECT_NE(r2.error().message.find("--moved-mm"), std::string::npos);
  // Too few points: not checked, not named.
  auto r3 = CheckCameras(s.design, {}, CameraCheckOptions{});
  ASSERT_TRUE(r3.ok());
  for (const auto& c : *r3) EXPECT_TRUE(!c.moved && c.points == 0 && c.moved_mm < 0);
}

}  // namespace
}  // namespace facerig::recon
