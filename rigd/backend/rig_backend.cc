#include "rigd/backend/rig_backend.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <map>
#include <mutex>

namespace facerig::rigd {
namespace {
std::mutex& Mu() {
  static std::mutex mu;
  return mu;
}
using Factory = std::function<Result<std::unique_ptr<RigBackend>>(const DaemonConfig&)>;
// name -> factory (the config extension lives with the config's own registry)
std::map<std::string, Factory>& Providers() {
  static std::map<std::string, Factory> m;
  return m;
}
Error NotOffered(const std::string& backend, const char* part) {
  return MakeError(ErrorCode::kInvalidArgument, fmt::format("backend {} has no {}", backend, part));
}
}  // namespace

Result<std::unique_ptr<Camera>> RigBackend::MakeCamera(const CameraSpec&) { return NotOffered(name(), "cameras"); }
Result<std::unique_ptr<Trigger>> RigBackend::MakeTrigger(const TriggerContext&) {
  return NotOffered(name(), "trigger");
}
Result<std::unique_ptr<Feedback>> RigBackend::MakeFeedback(const RigSpec&) { return NotOffered(name(), "feedback"); }
Result<std::unique_ptr<Stage>> RigBackend::MakeStage() { return NotOffered(name(), "stage"); }
Result<std::unique_ptr<PortControl>> RigBackend::MakePortControl() { return NotOffered(name(), "USB port control"); }

void RegisterBackend(BackendProvider provider) {
  RegisterConfigExtension(provider.config);
  std::lock_guard lock(Mu());
  Providers()[provider.config.backend] = std::move(provider.create);
}

bool IsPluginBackend(const std::string& name) {
  std::lock_guard lock(Mu());
  return Providers().count(name) > 0;
}

Result<std::unique_ptr<RigBackend>> CreateBackend(const std::string& name, const DaemonConfig& config) {
  Factory create;
  {
    std::lock_guard lock(Mu());
    auto it = Providers().find(name);
    if (it == Providers().end()) {
      std::vector<std::string> have;
      for (const auto& [k, v] : Providers()) have.push_back(k);
      return MakeError(ErrorCode::kNotFound,
                       fmt::format("no backend '{}' in this build (plug-ins: {}; the sim needs FACERIG_SIM_BACKEND=ON)",
                                   name, have.empty() ? "none" : fmt::format("{}", fmt::join(have, ", "))));
    }
    create = it->second;
  }
  return create(config);
}

}  // namespace facerig::rigd
