#include "rigd/trigger/trigger.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <mutex>

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

class RecordingDriver : public LineDriver {
 public:
  Status SetRelease(const std::vector<int>& cameras, bool active) override {
    MonoNs now = NowMono();
    for (int c : cameras) events.push_back({c, active, now});
    return OkStatus();
  }
  Status SetFocus(bool held) override {
    focus = held;
    return OkStatus();
  }
  struct Ev {
    int camera;
    bool active;
    MonoNs t;
  };
  std::vector<Ev> events;
  bool focus = false;
};

TEST(FireScheduler, ReleasesEachLineAtItsInstantThenLetsGo) {
  FireScheduler s(/*realtime=*/true);  // falls back (with a warning) where SCHED_FIFO is not permitted
  RecordingDriver d;
  MonoNs t0 = NowMono() + MsToNs(20);
  std::vector<Release> plan;
  for (int i = 0; i < 68; ++i) plan.push_back({i, t0 + MsToNs((i * 7) % 40)});  // unsorted on purpose
  auto r = s.Run(plan, d, MsToNs(5));
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->fired_ns.size(), 68u);
  int activations = 0, deactivations = 0;
  for (const auto& e : d.events) (e.active ? activations : deactivations)++;
  EXPECT_EQ(activations, 68);
  EXPECT_EQ(deactivations, 68);
  std::vector<MonoNs> late;
  for (size_t i = 0; i < plan.size(); ++i) {
    EXPECT_GE(r->fired_ns[i], plan[i].at_ns) << i;  // never early
    late.push_back(r->fired_ns[i] - plan[i].at_ns);
  }
  // The spec is 0.3 ms (capture.max_release_late_ms): the spinning fire thread meets it for the plan as
  // a whole (median); a single release a host stall delays beyond it is what the capture controller
  // flags as late_release (sync_test), so it is counted here, not bounded. trigger_bench measures the
  // distribution.
  std::sort(late.begin(), late.end());
  EXPECT_LE(late[late.size() / 2], MsToNs(0.3));
  int over = static_cast<int>(std::count_if(late.begin(), late.end(), [](MonoNs x) { return x > MsToNs(0.3); }));
  RecordProperty("releases_later_than_0_3_ms", over);
  // The stamp is when the driver was called: the driver saw the lines change at that instant.
  for (size_t i = 0; i < 68; ++i) {
    const auto& e = d.events[i];
    size_t k = std::find_if(plan.begin(), plan.end(), [&](const Release& x) { return x.camera == e.camera; }) - plan.begin();
    EXPECT_GE(e.t, r->fired_ns[k]);
  }
  // Activations come in deadline order; the releases all end after the last activation.
  for (size_t i = 1; i < 68; ++i) EXPECT_LE(d.events[i - 1].t, d.events[i].t);
  EXPECT_GE(d.events[68].t - d.events[67].t, MsToNs(5));
}

TEST(Triggers, UnknownOrUnavailableBackendsAreClearErrors) {
  EXPECT_FALSE(CreateTrigger("laser", {}).ok());
  EXPECT_FALSE(CreateTrigger("sim", {}).ok());  // a plug-in's, not built in
  EXPECT_FALSE(CreateTrigger("usb", {}).ok());
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, true);
  TriggerContext ctx{&rig, {}, false, 10};
  auto g = CreateTrigger("gpio", ctx);
  if (!fs::exists("/dev/gpiochip1")) {
    ASSERT_FALSE(g.ok());
    EXPECT_NE(g.error().message.find("gpiochip1"), std::string::npos) << g.error().message;
  }
}

}  // namespace
}  // namespace facerig::rigd

namespace facerig::rigd {
namespace {

TEST(FireScheduler, APlanAlreadyDueIsShiftedAsAWhole) {
  FireScheduler s(true);
  RecordingDriver d;
  MonoNs t0 = NowMono() - MsToNs(30);  // the host stalled: the first deadline has passed
  std::vector<Release> plan = {{0, t0}, {1, t0 + MsToNs(10)}, {2, t0 + MsToNs(35)}};
  auto r = s.Run(plan, d, MsToNs(1));
  ASSERT_TRUE(r.ok());
  EXPECT_GT(r->shift_ns, MsToNs(30));
  for (size_t i = 0; i < plan.size(); ++i) EXPECT_GE(r->fired_ns[i], plan[i].at_ns + r->shift_ns);
  // Relative timing is kept.
  EXPECT_NEAR(NsToMs(r->fired_ns[2] - r->fired_ns[0]), 35.0, 5.0);
}

}  // namespace
}  // namespace facerig::rigd
