// A decoded photo with the calibrated camera that took it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"

namespace facerig {

struct Photo {
  RigCamera camera;            // intrinsics at the photo's own resolution
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;    // row-major RGB, 3 bytes per pixel
};

// Decodes files[i] (JPEG) taken by the camera with body serial serials[i]; the calibration's
// intrinsics are scaled when the photo is smaller or larger than the calibrated image. Files with no
// calibrated camera or that do not decode are skipped and named in `skipped` (with the reason).
// kNotFound when no photo is usable.
Result<std::vector<Photo>> LoadPhotos(const std::vector<RigCamera>& cams, const std::vector<std::filesystem::path>& files,
                                      const std::vector<std::string>& serials, std::vector<std::string>* skipped = nullptr);

}  // namespace facerig
