// The sim plug-in backend: its config section, its registration hook, the hardware it builds, its
// commands, and its trigger over hw_sim's lines.
#include "rigd/sim/sim_backend.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "common/fs/atomic_file.h"
#include "rigd/capture/hardware.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;
const fs::path kConfig = fs::path(FACERIG_SOURCE_DIR) / "config";

fs::path TestDir(const std::string& name) {
  fs::path dir = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  fs::copy_file(kConfig / "rig.json", dir / "rig.json", fs::copy_options::overwrite_existing);
  return dir;
}

TEST(SimBackend, TheShippedSimConfigLoadsThroughTheHook) {
  RegisterSimBackend();
  auto c = LoadDaemonConfig(kConfig / "rigd-sim.json", "/tmp/state");
  ASSERT_TRUE(c.ok()) << c.error().ToString();
  EXPECT_EQ(c->backends.camera, "sim");
  EXPECT_EQ(c->backends.usb_control, "sim");  // the camera plug-in's, by default
  const sim::SimOptions* o = SimOptionsOf(*c);
  ASSERT_NE(o, nullptr);
  EXPECT_DOUBLE_EQ(o->image_scale, 0.0625);
  EXPECT_EQ(o->images, "render");
  EXPECT_TRUE(fs::exists(o->ict_dir)) << o->ict_dir;
  EXPECT_TRUE(fs::exists(o->expressions_file)) << o->expressions_file;
  // The real rig's config has no sim section and gets the sim's defaults without using them.
  auto real = LoadDaemonConfig(kConfig / "rigd.json", "/var/lib/rigd");
  ASSERT_TRUE(real.ok()) << real.error().ToString();
  EXPECT_EQ(real->backends.usb_control, "libusb");
  EXPECT_EQ(real->section_json.at("sim"), "");
}

// Writes `text` as `dir`/`name`, loads it, and returns the load's error message ("" if it loaded).
std::string Refusal(const fs::path& dir, const std::string& name, const std::string& text) {
  EXPECT_TRUE(AtomicWriteFile(dir / name, text).ok());
  auto c = LoadDaemonConfig(dir / name, dir);
  return c.ok() ? std::string() : c.error().message;
}

TEST(SimBackend, PartsWithoutItsCamerasAndBadFieldsAreNamed) {
  RegisterSimBackend();
  fs::path dir = TestDir("sim_backend_config");
  const std::string mixed = Refusal(dir, "mixed.json", R"({
  "rig_file": "rig.json",
  "backends": { "camera": "gphoto2", "trigger": "gpio", "feedback": "sim", "stage": "none" }
})");
  EXPECT_NE(mixed.find("mixed.json:3: /backends/feedback: feedback sim needs the sim camera backend"),
            std::string::npos)
      << mixed;
  const std::string gpio = Refusal(dir, "gpio.json", R"({
  "rig_file": "rig.json",
  "backends": { "camera": "sim", "trigger": "gpio", "feedback": "sim", "stage": "sim" }
})");
  EXPECT_NE(gpio.find("/backends/trigger: the gpio trigger needs real cameras"), std::string::npos) << gpio;
  const std::string field = Refusal(dir, "field.json", R"({
  "rig_file": "rig.json",
  "backends": { "camera": "sim", "trigger": "sim", "feedback": "sim", "stage": "sim" },
  "sim": { "image_scale": "small",
           "write_msec": 3 }
})");
  EXPECT_NE(field.find("field.json:4: /sim/image_scale"), std::string::npos) << field;
  EXPECT_NE(field.find("/sim/write_msec: unknown field"), std::string::npos) << field;
}

TEST(SimBackend, BuildsEveryPartFromOneWorldAndRegistersItsCommands) {
  RegisterSimBackend();
  fs::path dir = TestDir("sim_backend_hw");
  ASSERT_TRUE(AtomicWriteFile(dir / "rigd.json", R"({
  "rig_file": "rig.json",
  "backends": { "camera": "sim", "trigger": "sim", "feedback": "sim", "stage": "sim" },
  "sim": { "images": "pattern", "image_scale": 0.125, "write_ms": 5 }
})")
                  .ok());
  auto c = LoadDaemonConfig(dir / "rigd.json", dir / "state");
  ASSERT_TRUE(c.ok()) << c.error().ToString();
  auto hw = BuildHardware(*c);
  ASSERT_TRUE(hw.ok()) << hw.error().ToString();
  ASSERT_NE((*hw)->backend, nullptr);
  EXPECT_EQ((*hw)->backend->name(), "sim");
  sim::SimWorld* world = SimWorldOf((*hw)->backend.get());
  ASSERT_NE(world, nullptr);
  EXPECT_EQ((*hw)->cameras.size(), 68u);
  EXPECT_EQ((*hw)->trigger->name(), "sim");
  EXPECT_TRUE((*hw)->trigger->has_strobe());  // the rig file has a strobe line
  EXPECT_EQ((*hw)->feedback->name(), "sim");
  EXPECT_EQ((*hw)->ports->name(), "sim");
  EXPECT_FALSE((*hw)->stage->has_truth());  // pattern images: no rendered subject
  EXPECT_DOUBLE_EQ((*hw)->image_bytes_scale, 0.125 * 0.125);
  auto free_before = (*hw)->free_space(dir);
  ASSERT_TRUE(free_before.ok());
  EXPECT_GT(*free_before, 0u);

  CommandRegistry r;
  std::vector<std::string> logged;
  (*hw)->backend->RegisterCommands(
      r, [&logged](const std::string& kind, const std::string& camera, const std::string& message) {
        logged.push_back(kind + " " + camera + " " + message);
      });
  auto run = [&r](const std::string& command, nlohmann::json args) {
    Request q;
    q.command = command;
    q.arguments = std::move(args);
    return r.Dispatch(q);
  };
  Response bad = run("sim-fault", {{"kind", "gremlins"}});
  EXPECT_EQ(bad.result, kResultError);
  Response full = run("sim-fault", {{"kind", "host_disk_full"}});
  EXPECT_EQ(full.result, kResultSuccess) << full.text;
  ASSERT_EQ(logged.size(), 1u);
  EXPECT_EQ(logged[0], "sim_fault  host_disk_full");
  auto free_full = (*hw)->free_space(dir);  // the simulated full disk is what rigd sees
  ASSERT_TRUE(free_full.ok());
  EXPECT_EQ(*free_full, 0u);
  EXPECT_EQ(run("sim-clear", nlohmann::json::object()).result, kResultSuccess);
  auto free_after = (*hw)->free_space(dir);
  ASSERT_TRUE(free_after.ok());
  EXPECT_GT(*free_after, 0u);
}

TEST(SimBackend, WithoutTheHookTheNameIsUnknown) {
  // CreateBackend names what this build has; a config naming an unregistered plug-in fails at load
  // (daemon_config_test covers the message there).
  auto b = CreateBackend("laser", DaemonConfig{});
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.error().message.find("no backend 'laser'"), std::string::npos) << b.error().message;
  EXPECT_NE(b.error().message.find("sim"), std::string::npos) << b.error().message;
}

TEST(SimTrigger, SimTriggerExposesTheSimBodies) {
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, true);
  sim::SimOptions o;
  o.write_ms = 1;
  o.image_scale = 1.0 / 64;
  o.jitter_ms = 0;  // the trigger's plumbing, not the bodies' jitter (sim_world_test, sync_test)
  sim::SimWorld world(rig, o, fs::path(FACERIG_BINARY_DIR) / "test-tmp/trigger", sim::MakePatternSource(1));
  auto t = MakeSimTrigger(&world, TriggerContext{&rig, {}, false, 10});
  ASSERT_TRUE(t);
  ASSERT_TRUE(t->SetFocus(true).ok());
  MonoNs at = NowMono() + MsToNs(10);
  auto fired = t->Fire(std::vector<Release>{{3, at}, {50, at}});
  ASSERT_TRUE(fired.ok());
  sim::ExposureEvent a, b;
  ASSERT_TRUE(world.WaitExposure(&a, NowMono() + MsToNs(500)));
  ASSERT_TRUE(world.WaitExposure(&b, NowMono() + MsToNs(500)));
  EXPECT_EQ(a.camera, 3);  // 60 ms body before the 95 ms body
  EXPECT_EQ(b.camera, 50);
  EXPECT_NEAR(NsToMs(a.time_ns - fired->fired_ns[0]), world.TrueLagMs(3), 0.5);
}

TEST(SimTrigger, TheStrobeFiresAfterTheReleasesWhereThePlanPutsIt) {
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, true);
  ASSERT_TRUE(rig.strobe.has_value());
  sim::SimOptions o;
  o.write_ms = 1;
  o.image_scale = 1.0 / 64;
  sim::SimWorld world(rig, o, fs::path(FACERIG_BINARY_DIR) / "test-tmp/trigger_strobe", sim::MakePatternSource(1));
  auto t = MakeSimTrigger(&world, TriggerContext{&rig, {}, false, 10});
  ASSERT_TRUE(t);
  EXPECT_TRUE(t->has_strobe());
  MonoNs at = NowMono() + MsToNs(10);
  FirePlan plan(std::vector<Release>{{0, at}, {1, at + MsToNs(3)}});
  plan.strobe_ns = at + MsToNs(60);
  auto fired = t->Fire(plan);
  ASSERT_TRUE(fired.ok());
  EXPECT_TRUE(fired->strobe_error.empty());
  EXPECT_GE(fired->strobe_fired_ns, plan.strobe_ns);
  EXPECT_GE(fired->strobe_fired_ns, fired->fired_ns[1]);
  // A strobe before a release is refused whole: nothing fires.
  FirePlan bad(std::vector<Release>{{0, at + MsToNs(500)}});
  bad.strobe_ns = at + MsToNs(400);
  EXPECT_FALSE(t->Fire(bad).ok());
  // A rig file without a strobe line: the trigger says so.
  RigSpec bare = rig;
  bare.strobe.reset();
  auto t2 = MakeSimTrigger(&world, TriggerContext{&bare, {}, false, 10});
  ASSERT_TRUE(t2);
  EXPECT_FALSE(t2->has_strobe());
  FirePlan p2(std::vector<Release>{{0, NowMono() + MsToNs(10)}});
  p2.strobe_ns = NowMono() + MsToNs(80);
  auto f2 = t2->Fire(p2);
  ASSERT_TRUE(f2.ok());
  EXPECT_EQ(f2->strobe_fired_ns, 0);
  EXPECT_NE(f2->strobe_error.find("strobe"), std::string::npos) << f2->strobe_error;
}

}  // namespace
}  // namespace facerig::rigd
