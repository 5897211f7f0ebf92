#include "common/base/time.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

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

// Work that waits on a device, on a host whose cores are all busy: the wall time grows by the time the
// thread waits for a CPU after each wake-up, its own time does not. The "device" here is 100 sleeps of
// 1 ms; what a sleep may overrun by itself (timer slack, 50 us by default, plus hrtimer latency) bounds
// the own time from above: 100 x (1 ms + 0.3 ms) is generous for that and far below what the host
// load adds to the wall time when it adds anything.
TEST(TimeTest, OwnTimeLeavesOutTheWaitForACpu) {
  if (ThreadRunDelayNs() < 0) GTEST_SKIP() << "this kernel does not report run_delay";
  std::atomic<bool> stop{false};
  std::vector<std::thread> hogs;
  for (unsigned i = 0; i < 4 * std::max(1u, std::thread::hardware_concurrency()); ++i) {
    hogs.emplace_back([&] {
      while (!stop) {
      }
    });
  }
  OwnTimer t;
  for (int i = 0; i < 100; ++i) SleepUntilMono(NowMono() + kNsPerMs);
  const double own_ms = NsToMs(t.ns()), wall_ms = NsToMs(NowMono() - t.wall0);
  stop = true;
  for (auto& h : hogs) h.join();
  EXPECT_GE(own_ms, 100.0);
  EXPECT_LE(own_ms, 130.0) << "wall " << wall_ms << " ms";
  EXPECT_GE(wall_ms, own_ms);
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
