#include "common/session/layout.h"

#include <gtest/gtest.h>

namespace facerig::session {
namespace {

TEST(Layout, EveryPathOfTheTreeAsDocumented) {
  const std::filesystem::path root = "/data/sessions";
  const auto session = Layout::SessionDir(root, "S0001", "S0001_20261218T101500Z");
  EXPECT_EQ(session, "/data/sessions/subjects/S0001/S0001_20261218T101500Z");
  const auto capture = Layout::CaptureDir(session, 3, "mouth_stretch", 2);
  EXPECT_EQ(capture, session / "03_mouth_stretch" / "take2");
  EXPECT_EQ(Layout::ImageName("F07", "043100000008"), "F07_043100000008.jpg");
  EXPECT_EQ(Layout::ImagePath(capture, "F07", "043100000008"), capture / "F07_043100000008.jpg");
  EXPECT_EQ(Layout::TruthDir(capture), capture / "truth");
  EXPECT_EQ(Layout::LagCalibrationDir(root, "T1-0001-ab"), root / "calibration" / "T1-0001-ab");
  const auto target = Layout::TargetCaptureDir(root, "T1-0002-cd");
  EXPECT_EQ(target, root / "calibration" / "target_T1-0002-cd");
  EXPECT_EQ(Layout::GeometryDir(target), target / "geometry");
  EXPECT_EQ(Layout::CamerasFile(Layout::GeometryDir(target)), target / "geometry" / "params.json");
  // Expressions past the ninth keep the folders in protocol order when listed by name.
  EXPECT_LT(Layout::CaptureDir(session, 9, "a", 1).string(), Layout::CaptureDir(session, 10, "a", 1).string());
}

}  // namespace
}  // namespace facerig::session
