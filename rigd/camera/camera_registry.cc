#include <fmt/format.h>

#include <mutex>

#include "rigd/camera/camera.h"

namespace facerig::rigd {
namespace {
std::mutex& Mu() {
  static std::mutex mu;
  return mu;
}
std::map<std::string, CameraFactory>& Table() {
  static std::map<std::string, CameraFactory> table = {{"sim", MakeSimCamera}, {"gphoto2", MakeGphoto2Camera}};
  return table;
}
}  // namespace

void CameraRegistry::Register(const std::string& name, CameraFactory factory) {
  std::lock_guard lock(Mu());
  Table()[name] = std::move(factory);
}

Result<std::unique_ptr<Camera>> CameraRegistry::Create(const std::string& name, const CameraSpec& spec,
                                                       const CameraBackendContext& context) {
  CameraFactory f;
  {
    std::lock_guard lock(Mu());
    auto it = Table().find(name);
    if (it == Table().end()) {
      return MakeError(ErrorCode::kNotFound, fmt::format("no camera backend '{}'", name));
    }
    f = it->second;
  }
  return f(spec, context);
}

std::vector<std::string> CameraRegistry::Names() {
  std::lock_guard lock(Mu());
  std::vector<std::string> out;
  for (const auto& [k, v] : Table()) out.push_back(k);
  return out;
}

}  // namespace facerig::rigd
