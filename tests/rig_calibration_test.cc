// Rig calibration from images (issue #15 part 1), at test scale: the simulated rig's 68 cameras as
// mounted (the design in config/rig.json plus hw_sim's private mounting tolerance: a few mm, about a
// degree, focal length +-1 %, principal point, distortion) photograph the calibration target (a
// speckled sphere whose true radius, placement and pattern are hw_sim's) at 1/16 resolution;
// recon/calib calibrates them with Debian's COLMAP. Bars (the issue's): median reprojection error
// <= 0.5 px; after a similarity alignment onto the true cameras, every centre within 1 mm and every
// rotation within 0.05 deg; a camera displaced by 3 mm, and another turned by 0.3 deg, in a later
// calibration are detected and named, and no other camera is.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <filesystem>

#include "common/camera/rig_io.h"
#include "common/config/config_reader.h"
#include "common/fs/atomic_file.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/render_source.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/scene.h"
#include "hw_sim/render/target.h"
#include "recon/calib/rig_calibration.h"
#include "recon/register/similarity.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

RigSpec Rig() {
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  EXPECT_TRUE(r.ok());
  RigSpec rig = ReadRigSpec(*r, false);
  EXPECT_TRUE(r->Finish().ok()) << r->Finish().error().ToString();
  return rig;
}

// Photos of target placement `pose` by the true cameras; returns the cameras at the photos' scale.
std::vector<RigCamera> Photograph(const RigSpec& rig, uint64_t seed, int pose,
                                  const std::map<std::string, sim::CameraDisplacement>& moved, const fs::path& dir,
                                  std::vector<TargetPhoto>* photos) {
  const auto& w = testing::World();
  Eigen::Vector3d aim = sim::RigTarget(w.model);
  sim::TargetScene target(rig.calibration_target, aim, pose, seed);
  std::vector<RigCamera> cams;
  fs::create_directories(dir);
  sim::RenderOptions ro;
  ro.seed = seed;
  for (const auto& c0 : sim::MakeRigCameras(rig, aim, seed, {}, moved)) {
    RigCamera cam = c0.Scaled(1.0 / 16);
    sim::Image8 img = target.renderer().Render(cam, ro);
    auto jpeg = sim::CameraJpeg(img, cam.model, cam.serial, "2026:12:17 10:00:00");
    EXPECT_TRUE(jpeg.ok());
    fs::path f = dir / ImageName(cam);
    EXPECT_TRUE(AtomicWriteFile(f, *jpeg).ok());
    photos->push_back({cam.name, cam.serial, f});
    cams.push_back(cam);
  }
  return cams;
}

struct Errors {
  double max_center_mm = 0, max_rotation_deg = 0, max_focal_fraction = 0;
  std::string worst_center, worst_rotation;
};

// Calibrated against true cameras after the similarity of the calibrated centres onto the true ones.
Errors Compare(const std::vector<RigCamera>& est, const std::vector<RigCamera>& truth) {
  Eigen::MatrixXd A(est.size(), 3), B(est.size(), 3);
  for (size_t i = 0; i < est.size(); ++i) {
    A.row(i) = est[i].Center().transpose();
    B.row(i) = truth[est[i].index].Center().transpose();
  }
  Similarity g = FitSimilarity(A, B);
  Errors e;
  for (size_t i = 0; i < est.size(); ++i) {
    const RigCamera& t = truth[est[i].index];
    double dc = (g.Apply(Eigen::Vector3d(A.row(i).transpose())) - t.Center()).norm();
    double dr = Eigen::AngleAxisd(est[i].R * g.R.transpose() * t.R.transpose()).angle() * 180 / M_PI;
    double df = std::abs(est[i].fx / t.fx - 1);
    if (dc > e.max_center_mm) e.max_center_mm = dc, e.worst_center = est[i].name;
    if (std::abs(dr) > e.max_rotation_deg) e.max_rotation_deg = std::abs(dr), e.worst_rotation = est[i].name;
    e.max_focal_fraction = std::max(e.max_focal_fraction, df);
  }
  return e;
}

TEST(RigCalibration, FromTargetPhotosMeetsTheBarsAndNamesMovedCameras) {
  const RigSpec rig = Rig();
  ASSERT_GT(rig.calibration_target.radius_mm, 0);
  const fs::path root = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / "rig_calibration";
  fs::remove_all(root);
  const uint64_t seed = 1501;
  CalibrateOptions o;

  std::vector<TargetPhoto> photos;
  auto truth = Photograph(rig, seed, 0, {}, root / "photos0", &photos);
  auto cal = CalibrateRig(rig, photos, root / "cal0", o);
  ASSERT_TRUE(cal.ok()) << cal.error().ToString();
  EXPECT_TRUE(cal->missing.empty()) << fmt::format("{}", fmt::join(cal->missing, ","));
  ASSERT_EQ(cal->cameras.size(), rig.cameras.size());
  EXPECT_EQ(cal->scale_source, "target");
  Errors e = Compare(cal->Cameras(), truth);
  std::fprintf(stderr,
               "calibration: median reprojection %.3f px, %d points, max centre error %.3f mm (%s), max rotation "
               "error %.4f deg (%s), max focal error %.3f %%, target/design scale %.5f, %.0f s\n",
               cal->median_reproj_px, cal->points, e.max_center_mm, e.worst_center.c_str(), e.max_rotation_deg,
               e.worst_rotation.c_str(), 100 * e.max_focal_fraction, cal->nominal_scale_ratio, cal->seconds);
  EXPECT_LE(cal->median_reproj_px, 0.5);
  EXPECT_LE(e.max_center_mm, 1.0);
  EXPECT_LE(e.max_rotation_deg, 0.05);
  // The files: params.json reads back as the calibrated cameras.
  auto back = ReadParamsJson(root / "cal0" / "params.json");
  ASSERT_TRUE(back.ok()) << back.error().ToString();
  ASSERT_EQ(back->size(), cal->cameras.size());
  EXPECT_NEAR((*back)[7].Center().x(), cal->cameras[7].camera.Center().x(), 1e-6);

  // A later calibration (the target placed anew), with F07 shifted 3 mm and S12 turned 0.3 deg.
  std::map<std::string, sim::CameraDisplacement> moved;
  moved["F07"].shift_mm = Eigen::Vector3d(3, 0, 0);
  moved["S12"].rotate_deg = Eigen::Vector3d(0, 0.3, 0);
  std::vector<TargetPhoto> photos1;
  Photograph(rig, seed, 1, moved, root / "photos1", &photos1);
  auto previous = cal->Cameras();
  auto cal1 = CalibrateRig(rig, photos1, root / "cal1", o, &previous);
  ASSERT_TRUE(cal1.ok()) << cal1.error().ToString();
  std::string report;
  for (const auto& c : cal1->cameras) {
    if (c.moved_mm > 0.5 || c.moved_deg > 0.05) report += fmt::format(" {} {:.2f} mm {:.3f} deg;", c.camera.name, c.moved_mm, c.moved_deg);
  }
  std::fprintf(stderr, "moved: %s; over 0.5 mm / 0.05 deg:%s\n", fmt::format("{}", fmt::join(cal1->moved, ",")).c_str(),
               report.c_str());
  EXPECT_EQ(cal1->moved, (std::vector<std::string>{"F07", "S12"})) << report;
}

}  // namespace
}  // namespace facerig::recon
