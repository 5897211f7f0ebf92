#include "rigd/sim/sim_backend.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <map>
#include <thread>

#include "common/ict/ict_model.h"
#include "hw_sim/render/render_source.h"

namespace facerig::rigd {
namespace fs = std::filesystem;
namespace {

constexpr const char* kName = "sim";

// ---- The parts --------------------------------------------------------------------------------------

class SimDriver : public LineDriver {
 public:
  SimDriver(sim::SimWorld* world, bool strobe) : world_(world), strobe_(strobe) {}
  Status SetStrobe(bool active) override {
    if (!strobe_) return LineDriver::SetStrobe(active);
    if (active) world_->Strobe(NowMono());
    return OkStatus();
  }
  bool has_strobe() const override { return strobe_; }
  Status SetRelease(const std::vector<int>& cameras, bool active) override {
    if (!active) return OkStatus();
    MonoNs now = NowMono();
    for (int c : cameras) world_->Release(c, now);
    return OkStatus();
  }
  Status SetFocus(bool held) override {
    MonoNs now = NowMono();
    for (int c = 0; c < world_->num_cameras(); ++c) world_->SetFocus(c, held, now);
    return OkStatus();
  }

 private:
  sim::SimWorld* world_;
  bool strobe_;
};

class SimFeedback : public Feedback {
 public:
  explicit SimFeedback(sim::SimWorld* w) : world_(w) {
    thread_ = std::thread([this] {
      while (!stop_) {
        sim::ExposureEvent ev;
        if (world_->WaitExposure(&ev, NowMono() + 50 * kNsPerMs)) Push({ev.camera, ev.time_ns});
      }
    });
  }
  ~SimFeedback() override {
    stop_ = true;
    thread_.join();
  }
  std::string name() const override { return kName; }

 private:
  sim::SimWorld* world_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

class SimPortControl : public PortControl {
 public:
  explicit SimPortControl(sim::SimWorld* w) : world_(w) {}
  std::string name() const override { return kName; }
  Status Reset(const CameraSpec& camera) override { return world_->UsbReset(camera.index); }
  Result<std::string> PowerCycle(const CameraSpec& camera, double off_ms, MonoNs deadline) override {
    (void)deadline;
    SleepUntilMono(NowMono() + MsToNs(off_ms));
    FR_RETURN_IF_ERROR(world_->UsbPowerCycle(camera.index));
    return camera.usb_port;
  }

 private:
  sim::SimWorld* world_;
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
  void PoseBoard(int shot) override {
    scene_ = sim::Scene{};
    scene_.board_shot = shot;
    world_->SetScene(scene_);
  }
  Status ExportTruth(const fs::path& dir) override {
    return renders_ ? renders_->WriteTruthFor(scene_, dir) : OkStatus();
  }
  bool has_truth() const override { return renders_ != nullptr; }

 private:
  sim::SimWorld* world_;
  sim::RenderSource* renders_;
  sim::Scene scene_;
  std::map<std::string, uint64_t> takes_;
};

// ---- The backend ------------------------------------------------------------------------------------

class SimBackend : public RigBackend {
 public:
  static Result<std::unique_ptr<RigBackend>> Create(const DaemonConfig& config) {
    const sim::SimOptions* o = SimOptionsOf(config);
    if (!o)
      return MakeError(ErrorCode::kFailedPrecondition, "the config was loaded before the sim backend was registered");
    auto b = std::unique_ptr<SimBackend>(new SimBackend());
    b->options_ = *o;
    std::unique_ptr<sim::ImageSource> images;
    if (o->images == "render") {
      sim::RenderSourceOptions ro;
      ro.ict_dir = o->ict_dir.empty() ? DefaultIctDir() : fs::path(o->ict_dir);
      ro.expressions_file = o->expressions_file;
      ro.image_scale = o->image_scale;
      ro.levels = o->mesh_levels;
      ro.supersample = o->supersample;
      ro.motion_mm_per_s = o->motion_mm_per_s;
      ro.seed = o->seed;
      ro.truth_texture = o->truth_texture;
      ro.photometry = o->photometry;
      for (const auto& [pos, m] : o->moved_cameras) {
        ro.moved[pos] = {Eigen::Vector3d(m.shift_mm), Eigen::Vector3d(m.rotate_deg)};
      }
      FR_ASSIGN_OR_RETURN(auto src, sim::RenderSource::Create(config.rig, ro));
      b->renders_ = src.get();
      images = std::move(src);
    } else {
      images = sim::MakePatternSource(o->seed);
    }
    b->world_ = std::make_unique<sim::SimWorld>(config.rig, *o, config.state_dir, std::move(images));
    return std::unique_ptr<RigBackend>(std::move(b));
  }

  std::string name() const override { return kName; }
  sim::SimWorld* world() const { return world_.get(); }

  Result<std::unique_ptr<Camera>> MakeCamera(const CameraSpec& spec) override { return MakeSimCamera(spec, world()); }
  Result<std::unique_ptr<Trigger>> MakeTrigger(const TriggerContext& context) override {
    return MakeSimTrigger(world(), context);
  }
  Result<std::unique_ptr<Feedback>> MakeFeedback(const RigSpec&) override { return MakeSimFeedback(world()); }
  Result<std::unique_ptr<Stage>> MakeStage() override {
    return std::unique_ptr<Stage>(new SimStage(world(), renders_));
  }
  Result<std::unique_ptr<PortControl>> MakePortControl() override { return MakeSimPortControl(world()); }
  std::optional<uint64_t> FreeBytesOverride() const override {
    return world_->HostDiskFull() ? std::optional<uint64_t>(0) : std::nullopt;
  }
  double image_bytes_scale() const override { return options_.image_scale * options_.image_scale; }

  void RegisterCommands(CommandRegistry& r, EventLog log) override {
    r.Register("sim-fault", "injects a sim fault: kind, camera, count, factor, shift_ms, delay_ms",
               [this, log](const nlohmann::json& a) {
                 auto kind = ArgString(a, "kind");
                 if (!kind.ok()) return Response::Error(kind.error().ToString());
                 auto k = sim::ParseFaultKind(*kind);
                 if (!k.ok()) return Response::Error(k.error().ToString());
                 sim::Fault f;
                 f.kind = *k;
                 auto camera = ArgString(a, "camera", std::string());
                 if (!camera.ok()) return Response::Error(camera.error().ToString());
                 f.camera = *camera;
                 auto count = ArgInt(a, "count", 1, 1, 1000000);
                 if (!count.ok()) return Response::Error(count.error().ToString());
                 f.count = static_cast<int>(*count);
                 if (a.contains("factor") && a["factor"].is_number())
                   f.factor = std::clamp(a["factor"].get<double>(), 1e-4, 1.0);
                 if (a.contains("shift_ms") && a["shift_ms"].is_number()) {
                   f.shift_ms = std::clamp(a["shift_ms"].get<double>(), -200.0, 200.0);
                 }
                 if (a.contains("delay_ms") && a["delay_ms"].is_number()) {
                   f.delay_ms = std::clamp(a["delay_ms"].get<double>(), 0.0, 600000.0);
                 }
                 if (Status st = world_->Inject(f); !st.ok()) return Response::Error(st.error().ToString());
                 if (log) log("sim_fault", f.camera, *kind);
                 return Response::Ok(fmt::format("fault {} on {}", *kind, f.camera.empty() ? "host" : f.camera));
               });
    r.Register("sim-clear", "clears every sim fault", [this](const nlohmann::json&) {
      world_->ClearFaults();
      return Response::Ok("sim faults cleared");
    });
  }

 private:
  SimBackend() = default;
  sim::SimOptions options_;
  sim::RenderSource* renders_ = nullptr;  // owned by world_ (its image source); null for "pattern"
  std::unique_ptr<sim::SimWorld> world_;
};

std::shared_ptr<const ConfigSection> ParseSection(ConfigReader& r, const ConfigReader::Node* node,
                                                  const fs::path& config_dir) {
  auto s = std::make_shared<SimSection>();
  if (node) s->options = sim::ReadSimOptions(r, *node);
  s->options.expressions_file = ResolveConfigPath(config_dir, s->options.expressions_file).string();
  if (!s->options.ict_dir.empty()) s->options.ict_dir = ResolveConfigPath(config_dir, s->options.ict_dir).string();
  if (!r.has_errors()) {
    if (Status st = s->options.Check(); !st.ok()) {
      if (node)
        r.Fail(*node, "", st.error().message);
      else
        r.Fail(r.Root(), kName, st.error().message);
    }
  }
  return s;
}

}  // namespace

void RegisterSimBackend() {
  BackendProvider p;
  p.config.backend = kName;
  p.config.camera = p.config.trigger = p.config.feedback = p.config.stage = p.config.usb_control = true;
  p.config.trigger_uses_lines = true;
  p.config.parse = ParseSection;
  p.create = SimBackend::Create;
  RegisterBackend(std::move(p));
}

const sim::SimOptions* SimOptionsOf(const DaemonConfig& config) {
  const SimSection* s = config.Section<SimSection>(kName);
  return s ? &s->options : nullptr;
}

sim::SimWorld* SimWorldOf(const RigBackend* backend) {
  auto* b = dynamic_cast<const SimBackend*>(backend);
  return b ? b->world() : nullptr;
}

std::unique_ptr<Trigger> MakeSimTrigger(sim::SimWorld* world, const TriggerContext& context) {
  const bool strobe = context.rig && context.rig->strobe.has_value();
  return MakeLineTrigger(kName, std::make_unique<SimDriver>(world, strobe), context);
}

std::unique_ptr<Feedback> MakeSimFeedback(sim::SimWorld* world) { return std::make_unique<SimFeedback>(world); }

std::unique_ptr<PortControl> MakeSimPortControl(sim::SimWorld* world) {
  return std::make_unique<SimPortControl>(world);
}

}  // namespace facerig::rigd
