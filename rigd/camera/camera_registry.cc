#include <fmt/format.h>

#include "rigd/camera/camera.h"

namespace facerig::rigd {

std::vector<std::string> CameraNames() { return {"gphoto2"}; }

Result<std::unique_ptr<Camera>> CreateCamera(const std::string& name, const CameraSpec& spec) {
  if (name == "gphoto2") return MakeGphoto2Camera(spec);
  return MakeError(ErrorCode::kNotFound, fmt::format("no built-in camera backend '{}' (gphoto2)", name));
}

}  // namespace facerig::rigd
