#include "common/base/time.h"

#include <gtest/gtest.h>

namespace facerig {
namespace {

TEST(TimeTest, SleepUntilReachesDeadline) {
  MonoNs t = NowMono() + 3 * kNsPerMs;
  SleepUntilMono(t);
  EXPECT_GE(NowMono(), t);
  t = NowMono() + 2 * kNsPerMs;
  SleepUntilMonoSpin(t, 500 * kNsPerUs);
  MonoNs now = NowMono();
  EXPECT_GE(now, t);
}

TEST(TimeTest, WallFormats) {
  std::string iso = WallNowIso8601();
  ASSERT_EQ(iso.size(), 24u);
  EXPECT_EQ(iso[4], '-');
  EXPECT_EQ(iso.back(), 'Z');
  EXPECT_EQ(WallNowCompact().size(), 15u);
}

}  // namespace
}  // namespace facerig
