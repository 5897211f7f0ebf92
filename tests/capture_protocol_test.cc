// The FaceScape protocol end to end on 68 sim bodies (in process): pre-flight, lag calibration,
// 20 expressions, 1,360 rendered images verified on disk and in SQLite, with ground truth per capture.
#include <algorithm>
#include <set>

#include "common/fs/checksum.h"
#include "common/jpeg/jpeg_file.h"
#include "common/session/layout.h"
#include "recon/calib/intrinsics.h"
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

// The two calibration runs an operator makes before a subject, through the capture controller on the
// rendered sim rig: board shots (rigctl calibrate-intrinsics) and a target placement (rigctl
// calibrate-rig) are stored as separate runs of their own kind, in their own folders, and recon's
// intrinsic calibration finds the board in every body's photos and calibrates all 68.
TEST(CaptureProtocol, BoardShotsAndTargetPlacementsAreSeparateRunsAndEveryBodyCalibrates) {
  testing::SimRig rig("calibration_runs", {{"sim", {{"images", "render"}, {"image_scale", 1.0 / 16}}},
                                           {"capture", {{"file_timeout_ms", 30000}}}});
  ASSERT_TRUE(rig.controller->Preflight().ok);
  auto boards = rig.controller->CaptureTarget(session::TargetKind::kBoard, 0, 5);
  ASSERT_TRUE(boards.ok()) << boards.error().ToString();
  ASSERT_EQ(boards->placements.size(), 5u);
  auto target = rig.controller->CaptureTarget(0, 1);
  ASSERT_TRUE(target.ok()) << target.error().ToString();
  auto board_run = rig.store->LatestTargetRun(session::TargetKind::kBoard);
  auto target_run = rig.store->LatestTargetRun(session::TargetKind::kSphere);
  ASSERT_TRUE(board_run.ok() && target_run.ok());
  ASSERT_EQ(board_run->size(), 5u);
  ASSERT_EQ(target_run->size(), 1u);
  EXPECT_EQ(target_run->front().target, session::TargetKind::kSphere);
  EXPECT_NE(target_run->front().folder.find("/target_"), std::string::npos);
  std::vector<recon::BoardPhoto> photos;
  for (int k = 0; k < 5; ++k) {
    const auto& c = (*board_run)[k];
    EXPECT_EQ(c.target, session::TargetKind::kBoard);
    EXPECT_EQ(c.target_pose, k);
    EXPECT_EQ(c.status, CaptureStatus::kComplete);
    EXPECT_NE(c.folder.find("/board_"), std::string::npos);
    EXPECT_TRUE(fs::exists(session::Layout::TruthDir(c.folder) / "boards.json"));
    auto imgs = rig.store->ImagesOf(c.id);
    ASSERT_EQ(imgs->size(), 68u);
    for (const auto& im : *imgs) {
      EXPECT_EQ(im.state, ImageState::kVerified);
      photos.push_back({im.position, im.serial, im.path, c.target_pose});
    }
  }
  recon::IntrinsicsOptions o;
  o.min_views = 5;
  auto ic = recon::CalibrateIntrinsics(rig.config.rig, photos, o);
  ASSERT_TRUE(ic.ok()) << ic.error().ToString();
  EXPECT_TRUE(ic->failed.empty()) << ic->ToJson()["failed"].dump();
  EXPECT_EQ(ic->bodies.size(), 68u);
  EXPECT_LE(ic->median_rms_px, 0.5);
}

TEST(CaptureProtocol, TwentyExpressionsGive1360VerifiedImages) {
  // Renders of 68 views can take seconds on a loaded 2-core machine: a generous file timeout.
  testing::SimRig rig("capture_protocol", {{"sim", {{"images", "render"}}}, {"capture", {{"file_timeout_ms", 30000}}}});
  PreflightReport pre = rig.controller->Preflight();
  ASSERT_TRUE(pre.ok) << pre.ToJson().dump(2);
  EXPECT_EQ(pre.cameras_ready, 68);
  auto cal = rig.controller->CalibrateLag(3);
  ASSERT_TRUE(cal.ok()) << cal.error().ToString();
  EXPECT_EQ(cal->lags.size(), 68u);
  rig.StartSubject("S0001");
  for (const std::string& e : FaceScapeProtocol()) {
    auto rep = rig.controller->Capture(e, false);
    ASSERT_TRUE(rep.ok()) << e << ": " << rep.error().ToString();
    EXPECT_EQ(rep->status, CaptureStatus::kComplete) << rep->ToJson().dump(2);
    EXPECT_EQ(rep->verified, 68);
    EXPECT_LT(rep->spread_ms, 5.0);
  }
  EXPECT_EQ(*rig.store->CountImages(ImageState::kVerified), 1360 + 3 * 68);
  auto session = rig.store->OpenSession();
  ASSERT_TRUE(session.ok() && session->has_value());
  auto caps = rig.store->CapturesOfSession((*session)->id);
  ASSERT_EQ(caps->size(), 20u);
  std::set<std::string> paths;
  for (const auto& c : *caps) {
    auto imgs = rig.store->ImagesOf(c.id);
    ASSERT_EQ(imgs->size(), 68u);
    for (const auto& im : *imgs) {
      ASSERT_EQ(im.state, ImageState::kVerified);
      ASSERT_TRUE(paths.insert(im.path).second);  // one file per camera per trigger
      EXPECT_EQ(fs::path(im.path), Layout::ImagePath(c.folder, im.position, im.serial));
      auto sha = Sha256File(im.path);
      ASSERT_TRUE(sha.ok());
      EXPECT_EQ(*sha, im.sha256);
      auto data = ReadFile(im.path);
      auto info = CheckJpeg(*data);
      ASSERT_TRUE(info.ok());
      EXPECT_EQ(info->exif.body_serial, im.serial);
    }
    // The session tree's place of this take (common/session/layout.h); SQLite is its only record.
    const auto& protocol = FaceScapeProtocol();
    const int ordinal =
        1 + static_cast<int>(std::find(protocol.begin(), protocol.end(), c.expression) - protocol.begin());
    EXPECT_EQ(fs::path(c.folder), Layout::CaptureDir((*session)->folder, ordinal, c.expression, c.take));
    EXPECT_FALSE(fs::exists(fs::path(c.folder) / "capture.json"));
    // Real renders with the simulator's truth of this very capture beside them.
    EXPECT_TRUE(fs::exists(fs::path(c.folder) / "truth/landmarks2d.json")) << c.folder;
    EXPECT_TRUE(fs::exists(fs::path(c.folder) / "truth/mesh_dense.ply"));
    auto truth = nlohmann::json::parse(*ReadFile(fs::path(c.folder) / "truth/truth.json"));
    EXPECT_EQ(truth["expression"], c.expression);
    EXPECT_EQ(truth["subject"], "S0001");
  }
  EXPECT_EQ(paths.size(), 1360u);
  // The cards were emptied only after verification.
  for (int i = 0; i < 68; ++i) EXPECT_TRUE(fs::is_empty(rig.world()->CardPath(i))) << i;
  EXPECT_EQ(*rig.store->IntegrityCheck(), "ok");
  // A second take of a captured expression needs "retake".
  EXPECT_EQ(rig.controller->Capture("smile", false).error().code, ErrorCode::kAlreadyExists);
  auto again = rig.controller->Capture("smile", true);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->take, 2);
}

}  // namespace
}  // namespace facerig::rigd
