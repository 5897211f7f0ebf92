#include "rigd/config/daemon_config.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "common/fs/atomic_file.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;
const fs::path kConfig = fs::path(FACERIG_SOURCE_DIR) / "config";

TEST(DaemonConfig, TheRealRigConfigLoads) {
  auto real = LoadDaemonConfig(kConfig / "rigd.json", "/var/lib/rigd");
  ASSERT_TRUE(real.ok()) << real.error().ToString();
  EXPECT_EQ(real->rig.cameras.size(), 68u);
  EXPECT_EQ(real->backends.camera, "gphoto2");
  EXPECT_EQ(real->backends.trigger, "gpio");
  EXPECT_EQ(real->backends.usb_control, "libusb");
  EXPECT_EQ(real->storage.root, fs::path("/var/lib/rigd/sessions"));
  EXPECT_EQ(real->control.socket, fs::path("/run/rigd/rigd.sock"));
  EXPECT_EQ(real->control.socket_mode, 0660);
  EXPECT_TRUE(real->sections.empty());  // no plug-in registered in this binary
}

// rigd's core knows no simulator: without the sim plug-in's hook (rigd/sim, FACERIG_SIM_BACKEND) the sim
// config is refused with the field and the names this build has.
TEST(DaemonConfig, ThePluginNamesAreUnknownWithoutTheirHook) {
  auto sim = LoadDaemonConfig(kConfig / "rigd-sim.json", "/tmp/state");
  ASSERT_FALSE(sim.ok());
  const std::string& m = sim.error().message;
  EXPECT_NE(m.find("/backends/camera"), std::string::npos) << m;
  EXPECT_NE(m.find("gphoto2"), std::string::npos) << m;
  EXPECT_NE(m.find("/sim: unknown field"), std::string::npos) << m;
}

TEST(DaemonConfig, ErrorsNameLineAndField) {
  fs::path dir = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / "daemon_config";
  fs::create_directories(dir);
  fs::copy_file(kConfig / "rig.json", dir / "rig.json", fs::copy_options::overwrite_existing);
  ASSERT_TRUE(AtomicWriteFile(dir / "bad.json", R"({
  "rig_file": "rig.json",
  "capture": { "spread_limit_ms": -3, "lead_msec": 4 },
  "control": { "socket_mode": "0666" }
})").ok());
  auto c = LoadDaemonConfig(dir / "bad.json", dir);
  ASSERT_FALSE(c.ok());
  const std::string& m = c.error().message;
  EXPECT_NE(m.find("bad.json:3: /capture/spread_limit_ms"), std::string::npos) << m;
  EXPECT_NE(m.find("/capture/lead_msec: unknown field"), std::string::npos) << m;
  EXPECT_NE(m.find("/control/socket_mode"), std::string::npos) << m;
  ASSERT_TRUE(AtomicWriteFile(dir / "norig.json", R"({"rig_file": "missing.json"})").ok());
  auto n = LoadDaemonConfig(dir / "norig.json", dir);
  ASSERT_FALSE(n.ok());
  EXPECT_NE(n.error().message.find("missing.json"), std::string::npos) << n.error().message;
}

}  // namespace
}  // namespace facerig::rigd
