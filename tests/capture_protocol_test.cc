// The FaceScape protocol end to end on 68 sim bodies (in process): pre-flight, lag calibration,
// 20 expressions, 1,360 rendered images verified on disk and in SQLite, with ground truth per capture.
#include <algorithm>
#include <set>

#include "common/fs/checksum.h"
#include "common/jpeg/jpeg_file.h"
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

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
