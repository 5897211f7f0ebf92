// The sim backend's cameras: a body of hw_sim's SimWorld, addressed by its rig index.
#include "hw_sim/rig/sim_world.h"
#include "rigd/sim/sim_backend.h"

namespace facerig::rigd {
namespace {

CardFile FromSim(const sim::CardFile& f) { return CardFile{f.folder, f.name, f.bytes}; }
sim::CardFile ToSim(const CardFile& f) { return sim::CardFile{f.folder, f.name, f.bytes}; }

class SimCamera : public Camera {
 public:
  SimCamera(const CameraSpec& spec, sim::SimWorld* world) : spec_(spec), world_(world) {}

  Result<CameraIdentity> Open() override {
    FR_ASSIGN_OR_RETURN(sim::BodyStatus s, world_->GetStatus(spec_.index));
    return CameraIdentity{s.serial, s.model, spec_.usb_port};
  }
  void Close() override {}
  Result<CameraStatus> GetStatus() override {
    FR_ASSIGN_OR_RETURN(sim::BodyStatus s, world_->GetStatus(spec_.index));
    return CameraStatus{s.battery_percent, s.card_free_mb, s.settings};
  }
  Status SetSetting(const std::string& key, const std::string& value) override {
    return world_->SetSetting(spec_.index, key, value);
  }
  Status TriggerCapture() override { return world_->TriggerCapture(spec_.index); }
  Result<std::vector<CardFile>> ListFiles() override {
    FR_ASSIGN_OR_RETURN(auto files, world_->ListFiles(spec_.index));
    std::vector<CardFile> out;
    for (const auto& f : files) out.push_back(FromSim(f));
    return out;
  }
  Result<std::optional<CardFile>> WaitFileAdded(MonoNs deadline) override {
    FR_ASSIGN_OR_RETURN(auto f, world_->WaitFileAdded(spec_.index, deadline));
    if (!f) return std::optional<CardFile>();
    return std::optional<CardFile>(FromSim(*f));
  }
  Result<std::string> ReadFile(const CardFile& file) override { return world_->ReadFile(spec_.index, ToSim(file)); }
  Status ReadFileTo(const CardFile& file, const PieceSink& sink) override {
    return world_->ReadFileTo(spec_.index, ToSim(file), sink);
  }
  Status DeleteFile(const CardFile& file) override { return world_->DeleteFile(spec_.index, ToSim(file)); }

 private:
  CameraSpec spec_;
  sim::SimWorld* world_;
};

}  // namespace

Result<std::unique_ptr<Camera>> MakeSimCamera(const CameraSpec& spec, sim::SimWorld* world) {
  if (!world) return MakeError(ErrorCode::kFailedPrecondition, "sim camera without a sim world");
  if (spec.index < 0 || spec.index >= world->num_cameras()) {
    return MakeError(ErrorCode::kNotFound, "camera index outside the sim rig");
  }
  return std::unique_ptr<Camera>(new SimCamera(spec, world));
}

}  // namespace facerig::rigd
