// Lag compensation, measured: after calibrate-lag the p99 exposure spread over 200 captures is within
// 1 ms; the same rig without compensation is over the 5 ms limit (frontal and side bodies differ by
// ~35 ms of shutter lag), and those captures are flagged.
#include <algorithm>
#include <string>

#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {

double P99(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(0.99 * v.size()))];
}

TEST(Sync, CalibratedSpreadP99WithinOneMsAndUncompensatedOverLimit) {
  testing::SimRig rig("sync", {{"sim", {{"image_scale", 1.0 / 64}, {"write_ms", 5}}},
                               {"capture", {{"max_release_late_ms", 0.3}}}});
  ASSERT_TRUE(rig.controller->Preflight().ok);
  auto cal = rig.controller->CalibrateLag(10);
  ASSERT_TRUE(cal.ok()) << cal.error().ToString();
  // The calibration recovers each body's true lag.
  for (int i = 0; i < 68; ++i) {
    const auto& pos = rig.config.rig.cameras[i].position;
    EXPECT_NEAR(cal->lags.at(pos).lag_ms, rig.hw->world->TrueLagMs(i), 0.1) << pos;
  }
  rig.StartSubject("S0100");
  // 200 accepted captures. A capture whose release lines the host delayed (the fire thread stalled
  // mid-plan, seen on shared VMs) is flagged late_release by rigd and retaken, as the console would.
  std::vector<double> spreads;
  int retaken = 0, k = 0;
  while (spreads.size() < 200 && k < 600) {
    auto rep = rig.controller->Capture("neutral", /*retake=*/k++ > 0);
    ASSERT_TRUE(rep.ok()) << rep.error().ToString();
    ASSERT_GE(rep->spread_ms, 0);
    if (rep->status == "flagged") {
      ++retaken;
      // A stall long enough also pushes the spread over the limit ("spread" is then listed first);
      // what matters is that every flagged compensated capture was a late release.
      const bool late = std::any_of(rep->flags.begin(), rep->flags.end(), [](const std::string& f) {
        return f.rfind("late_release:", 0) == 0;
      });
      ASSERT_TRUE(late) << rep->ToJson().dump();
      continue;
    }
    spreads.push_back(rep->spread_ms);
  }
  // How often the host stalls the fire thread is a property of the machine, not of rigd (6-60 per 200
  // accepted captures measured on the shared 2-core CI VMs; on the rig host a real-time kernel and an
  // isolated core are the remedy): recorded, not asserted. What is asserted: each such capture was
  // flagged, and for a reason that is true.
  std::printf("%d of %d captures retaken after a late release\n", retaken, k);
  RecordProperty("late_release_retakes", retaken);
  ASSERT_EQ(spreads.size(), 200u) << retaken << " retakes: the host stalls the fire thread most of the time";
  double p99 = P99(spreads);
  RecordProperty("p99_spread_ms_compensated", std::to_string(p99));
  EXPECT_LE(p99, 1.0);

  rig.controller->SetCompensation(false);
  std::vector<double> raw;
  for (int j = 0; j < 20; ++j) {
    auto rep = rig.controller->Capture("smile", j > 0);
    ASSERT_TRUE(rep.ok());
    raw.push_back(rep->spread_ms);
    EXPECT_EQ(rep->status, "flagged");
    EXPECT_TRUE(rep->retake_recommended);
    EXPECT_EQ(rep->flags.at(0), "spread");
  }
  EXPECT_GT(*std::min_element(raw.begin(), raw.end()), 5.0);
  std::printf("p99 spread: %.3f ms compensated, min %.2f ms uncompensated\n", p99,
              *std::min_element(raw.begin(), raw.end()));
}

}  // namespace
}  // namespace facerig::rigd
