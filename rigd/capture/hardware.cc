#include "rigd/capture/hardware.h"

#include "common/base/log.h"
#include "common/fs/atomic_file.h"

namespace facerig::rigd {

std::vector<CameraWorker*> Hardware::camera_ptrs() const {
  std::vector<CameraWorker*> out;
  for (const auto& c : cameras) out.push_back(c.get());
  return out;
}

namespace {
class NoStage : public Stage {
 public:
  void Pose(const std::string&, const std::string&) override {}
};
}  // namespace

Result<std::unique_ptr<Hardware>> BuildHardware(const DaemonConfig& config) {
  auto hw = std::make_unique<Hardware>();
  const BackendOptions& b = config.backends;
  // LoadDaemonConfig requires a plug-in's cameras wherever one of its parts is named.
  if (IsPluginBackend(b.camera)) {
    FR_ASSIGN_OR_RETURN(hw->backend, CreateBackend(b.camera, config));
  }
  RigBackend* plugin = hw->backend.get();
  auto from_plugin = [plugin](const std::string& name) { return plugin && name == plugin->name(); };
  for (const CameraSpec& spec : config.rig.cameras) {
    FR_ASSIGN_OR_RETURN(auto cam, plugin ? plugin->MakeCamera(spec) : CreateCamera(b.camera, spec));
    hw->cameras.push_back(std::make_unique<CameraWorker>(spec, std::move(cam), b.verify_serial));
  }
  TriggerContext tctx{&config.rig, hw->camera_ptrs(), config.capture.realtime, config.capture.pulse_ms};
  FR_ASSIGN_OR_RETURN(hw->trigger, from_plugin(b.trigger) ? plugin->MakeTrigger(tctx) : CreateTrigger(b.trigger, tctx));
  FR_ASSIGN_OR_RETURN(hw->feedback, from_plugin(b.feedback) ? plugin->MakeFeedback(config.rig)
                                                            : CreateFeedback(b.feedback, config.rig));
  if (from_plugin(b.stage)) {
    FR_ASSIGN_OR_RETURN(hw->stage, plugin->MakeStage());
  } else {
    hw->stage = std::make_unique<NoStage>();
  }
  auto ports = from_plugin(b.usb_control) ? plugin->MakePortControl() : CreatePortControl(b.usb_control);
  if (ports.ok()) {
    hw->ports = std::move(ports).value();
  } else {
    // Capture works without it; only the recovery of a hung body is lost, so say so and go on.
    Logger("rigd")->warn("USB recovery unavailable ({}): a hung body will be marked offline only "
                         "(backends.usb_control)", ports.error().ToString());
    hw->ports = std::move(CreatePortControl("none")).value();
  }
  if (plugin) hw->image_bytes_scale = plugin->image_bytes_scale();
  hw->free_space = [plugin](const std::filesystem::path& p) -> Result<uint64_t> {
    if (plugin) {
      if (auto bytes = plugin->FreeBytesOverride()) return *bytes;
    }
    // The folder may not exist yet: ask about its nearest existing parent.
    std::filesystem::path q = p;
    std::error_code ec;
    while (!q.empty() && !std::filesystem::exists(q, ec)) q = q.parent_path();
    return FreeBytes(q.empty() ? std::filesystem::path(".") : q);
  };
  return hw;
}

std::unique_ptr<RecoveryLadder> MakeRecoveryLadder(const DaemonConfig& config, Hardware* hw,
                                                   RecoveryLadder::EventLog log) {
  return std::make_unique<RecoveryLadder>(hw->ports.get(), config.usb_recovery, std::move(log));
}

}  // namespace facerig::rigd
