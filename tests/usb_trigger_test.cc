// The "usb" trigger (gphoto2 trigger_capture on every worker in parallel) on the sim rig: captures
// complete, and their exposure spread is measured from X-sync and reported honestly: PTP release
// latency varies by tens of ms, so captures come out over the 5 ms limit and are flagged.
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {

TEST(UsbTrigger, CapturesCompleteWithTheirSpreadMeasuredAndFlagged) {
  testing::SimRig rig("usb_trigger", {{"backends", {{"trigger", "usb"}}}, {"capture", {{"sync", "shutter"}}}});
  ASSERT_EQ(rig.hw->trigger->name(), "usb");
  ASSERT_TRUE(rig.controller->Preflight().ok);
  rig.StartSubject("S0400");
  double max_spread = 0;
  for (const char* e : {"neutral", "smile", "grin"}) {
    auto rep = rig.controller->Capture(e, false);
    ASSERT_TRUE(rep.ok()) << rep.error().ToString();
    EXPECT_EQ(rep->verified, 68);  // every file still arrives
    ASSERT_GE(rep->spread_ms, 0);  // measured, not assumed
    max_spread = std::max(max_spread, rep->spread_ms);
    if (rep->spread_ms > 5) {
      EXPECT_EQ(rep->status, CaptureStatus::kFlagged);
      EXPECT_EQ(rep->flags.at(0), "spread");
    }
  }
  EXPECT_GT(max_spread, 5.0);  // 2-35 ms release latency over 68 bodies
}

}  // namespace
}  // namespace facerig::rigd
