#include "rigd/capture/hardware.h"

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
class SimStage : public Stage {
 public:
  explicit SimStage(sim::SimWorld* w) : world_(w) {}
  void Pose(const std::string& subject, const std::string& expression) override {
    world_->SetScene({subject, expression, std::hash<std::string>{}(subject)});
  }

 private:
  sim::SimWorld* world_;
};
}  // namespace

Result<std::unique_ptr<Hardware>> BuildHardware(const DaemonConfig& config) {
  auto hw = std::make_unique<Hardware>();
  const BackendOptions& b = config.backends;
  if (b.camera == "sim") {
    hw->world = std::make_unique<sim::SimWorld>(config.rig, config.sim, config.state_dir,
                                                sim::MakePatternSource(config.sim.seed));
  }
  CameraBackendContext cctx{hw->world.get()};
  for (const CameraSpec& spec : config.rig.cameras) {
    FR_ASSIGN_OR_RETURN(auto cam, CameraRegistry::Create(b.camera, spec, cctx));
    hw->cameras.push_back(std::make_unique<CameraWorker>(spec, std::move(cam), b.verify_serial));
  }
  TriggerContext tctx{&config.rig, hw->world.get(), hw->camera_ptrs(), config.capture.realtime,
                      config.capture.pulse_ms};
  FR_ASSIGN_OR_RETURN(hw->trigger, CreateTrigger(b.trigger, tctx));
  FeedbackContext fctx{&config.rig, hw->world.get()};
  FR_ASSIGN_OR_RETURN(hw->feedback, CreateFeedback(b.feedback, fctx));
  if (b.stage == "sim") {
    if (!hw->world) return MakeError(ErrorCode::kInvalidArgument, "stage sim needs the sim camera backend");
    hw->stage = std::make_unique<SimStage>(hw->world.get());
  } else {
    hw->stage = std::make_unique<NoStage>();
  }
  sim::SimWorld* world = hw->world.get();
  hw->free_space = [world](const std::filesystem::path& p) -> Result<uint64_t> {
    if (world && world->HostDiskFull()) return uint64_t{0};
    // The folder may not exist yet: ask about its nearest existing parent.
    std::filesystem::path q = p;
    std::error_code ec;
    while (!q.empty() && !std::filesystem::exists(q, ec)) q = q.parent_path();
    return FreeBytes(q.empty() ? std::filesystem::path(".") : q);
  };
  return hw;
}

}  // namespace facerig::rigd
