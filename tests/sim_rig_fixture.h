// An in-process simulated rig for integration tests: a rigd config derived from config/rigd-sim.json
// (test scale: small images, short card writes), its hardware, store, downloader and capture controller.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <string>

#include "common/fs/atomic_file.h"
#include "rigd/capture/capture_controller.h"
#include "rigd/sim/sim_backend.h"

namespace facerig::rigd::testing {

inline std::filesystem::path TestDir(const std::string& name) {
  auto d = std::filesystem::path(FACERIG_BINARY_DIR) / "test-tmp" / name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// Writes a sim rigd config into `dir` (with rig.json beside it); `extra` is merged over the defaults.
inline std::filesystem::path WriteSimConfig(const std::filesystem::path& dir, const nlohmann::json& extra = {}) {
  namespace fs = std::filesystem;
  fs::copy_file(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json", dir / "rig.json", fs::copy_options::overwrite_existing);
  nlohmann::json c = {{"rig_file", "rig.json"},
                      {"backends", {{"camera", "sim"}, {"trigger", "sim"}, {"feedback", "sim"}, {"stage", "sim"}}},
                      // Tests other than sync_test check behaviour, not timing: host stalls on a loaded CI machine must
                      // not turn their captures into late_release retakes.
                      // The sim's bodies have the measured shutter jitter of real ones (3-7 ms sd), so the rig uses
                      // flash-window sync as config/rigd-sim.json does.
                      {"capture",
                       {{"lead_ms", 20},
                        {"file_timeout_ms", 3000},
                        {"feedback_timeout_ms", 300},
                        {"pulse_ms", 10},
                        {"max_release_late_ms", 1000},
                        {"sync", "flash_window"},
                        // The sim bodies' drive-mode keys, as config/rigd-sim.json gives them.
                        {"drive_mode_settings",
                         {{"viewfinder", {{"viewfinder", "0"}, {"mirrorlockup", "0"}}},
                          {"mirror_lockup", {{"viewfinder", "0"}, {"mirrorlockup", "1"}}},
                          {"live_view", {{"viewfinder", "1"}}}}}}},
                      {"storage", {{"reserve_mb", 1}}},
                      {"usb_recovery", {{"power_off_ms", 50}, {"settle_ms", 20}}},
                      {"preflight", {{"min_card_free_mb", 100}}},
                      {"sim",
                       {{"image_scale", 1.0 / 32},
                        {"write_ms", 20},
                        {"usb_timeout_ms", 300},
                        {"images", "pattern"},
                        {"mesh_levels", 1},
                        {"truth_texture", 256},
                        {"expressions_file", (fs::path(FACERIG_SOURCE_DIR) / "config/expressions.json").string()}}}};
  if (extra.is_object()) c.merge_patch(extra);
  EXPECT_TRUE(AtomicWriteFile(dir / "rigd-test.json", c.dump(2)).ok());
  return dir / "rigd-test.json";
}

struct SimRig {
  explicit SimRig(const std::string& name, const nlohmann::json& extra = {}) {
    RegisterSimBackend();
    dir = TestDir(name);
    auto cfg = LoadDaemonConfig(WriteSimConfig(dir, extra), dir / "state");
    EXPECT_TRUE(cfg.ok()) << cfg.error().ToString();
    config = *cfg;
    Open();
  }
  void Open() {
    auto hw_or = BuildHardware(config);
    EXPECT_TRUE(hw_or.ok()) << hw_or.error().ToString();
    hw = std::move(hw_or).value();
    std::filesystem::create_directories(config.state_dir);
    auto st = Store::Open(config.storage.database);
    EXPECT_TRUE(st.ok());
    store = std::move(st).value();
    downloader = std::make_unique<Downloader>(config.download, config.storage.reserve_mb, store.get(),
                                              hw->camera_ptrs(), hw->free_space, nullptr);
    controller = std::make_unique<CaptureController>(config, hw.get(), store.get(), downloader.get(), nullptr);
    recovery = MakeRecoveryLadder(config, hw.get(), [s = store.get()](const std::string& kind, const std::string& camera,
                                                                       const std::string& msg) {
      s->LogEvent(kind, camera, 0, msg);
    });
    downloader->SetRecovery(recovery.get());
    controller->SetRecovery(recovery.get());
  }
  // rigd restarted: a new process's hardware (the sim's bodies read their cards again, with no event
  // queued), store and downloader over the same state folder.
  void Reopen() {
    controller.reset();
    recovery.reset();
    downloader.reset();
    store.reset();
    hw.reset();
    Open();
  }
  void StartSubject(const std::string& code) {
    SubjectInfo s;
    s.code = code;
    s.consent_scope = "research";
    ASSERT_TRUE(store->AddSubject(s).ok());
    ASSERT_TRUE(store->StartSession(code, config.storage.root, FaceScapeProtocol()).ok());
  }
  // The simulated rig's world: faults, cards and the truth of its timing.
  sim::SimWorld* world() const { return SimWorldOf(hw->backend.get()); }

  std::filesystem::path dir;
  DaemonConfig config;
  std::unique_ptr<Hardware> hw;
  std::unique_ptr<Store> store;
  std::unique_ptr<Downloader> downloader;
  std::unique_ptr<CaptureController> controller;
  std::unique_ptr<RecoveryLadder> recovery;
};

}  // namespace facerig::rigd::testing
