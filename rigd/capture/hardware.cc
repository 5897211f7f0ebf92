#include "rigd/capture/hardware.h"

#include <map>

#include "common/base/log.h"
#include "common/fs/atomic_file.h"
#include "hw_sim/render/render_source.h"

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
  SimStage(sim::SimWorld* w, sim::RenderSource* renders) : world_(w), renders_(renders) {}
  void Pose(const std::string& subject, const std::string& expression) override {
    // Each capture of (subject, expression) is a new take: the subject sits and performs anew.
    scene_ = {subject, expression, std::hash<std::string>{}(subject), takes_[subject + "|" + expression]++};
    world_->SetScene(scene_);
  }
  void PoseTarget(int pose) override {
    scene_ = sim::Scene{};
    scene_.target_pose = pose;
    world_->SetScene(scene_);
  }
  Status ExportTruth(const std::filesystem::path& dir) override {
    return renders_ ? renders_->WriteTruthFor(scene_, dir) : OkStatus();
  }
  bool has_truth() const override { return renders_ != nullptr; }

 private:
  sim::SimWorld* world_;
  sim::RenderSource* renders_;
  sim::Scene scene_;
  std::map<std::string, uint64_t> takes_;
};
}  // namespace

Result<std::unique_ptr<Hardware>> BuildHardware(const DaemonConfig& config) {
  auto hw = std::make_unique<Hardware>();
  const BackendOptions& b = config.backends;
  sim::RenderSource* renders = nullptr;
  if (b.camera == "sim") {
    std::unique_ptr<sim::ImageSource> images;
    if (config.sim.images == "render") {
      sim::RenderSourceOptions ro;
      ro.ict_dir = config.sim.ict_dir.empty() ? DefaultIctDir() : std::filesystem::path(config.sim.ict_dir);
      ro.expressions_file = config.sim.expressions_file;
      ro.image_scale = config.sim.image_scale;
      ro.levels = config.sim.mesh_levels;
      ro.supersample = config.sim.supersample;
      ro.motion_mm_per_s = config.sim.motion_mm_per_s;
      ro.seed = config.sim.seed;
      ro.truth_texture = config.sim.truth_texture;
      ro.photometry = config.sim.photometry;
      for (const auto& [pos, m] : config.sim.moved_cameras) {
        ro.moved[pos] = {Eigen::Vector3d(m.shift_mm), Eigen::Vector3d(m.rotate_deg)};
      }
      FR_ASSIGN_OR_RETURN(auto src, sim::RenderSource::Create(config.rig, ro));
      renders = src.get();
      images = std::move(src);
    } else {
      images = sim::MakePatternSource(config.sim.seed);
    }
    hw->world = std::make_unique<sim::SimWorld>(config.rig, config.sim, config.state_dir, std::move(images));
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
    hw->stage = std::make_unique<SimStage>(hw->world.get(), renders);
  } else {
    hw->stage = std::make_unique<NoStage>();
  }
  if (auto ports = CreatePortControl(b.usb_control, PortControlContext{hw->world.get()}); ports.ok()) {
    hw->ports = std::move(ports).value();
  } else {
    // Capture works without it; only the recovery of a hung body is lost, so say so and go on.
    Logger("rigd")->warn("USB recovery unavailable ({}): a hung body will be marked offline only "
                         "(backends.usb_control)", ports.error().ToString());
    hw->ports = std::move(CreatePortControl("none", {})).value();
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

std::unique_ptr<RecoveryLadder> MakeRecoveryLadder(const DaemonConfig& config, Hardware* hw,
                                                   RecoveryLadder::EventLog log) {
  return std::make_unique<RecoveryLadder>(hw->ports.get(), config.usb_recovery, std::move(log));
}

}  // namespace facerig::rigd
