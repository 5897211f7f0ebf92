#include "common/camera/photo.h"

#include <fmt/format.h>

#include <map>

#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"

namespace facerig {

Result<std::vector<Photo>> LoadPhotos(const std::vector<RigCamera>& cams, const std::vector<std::filesystem::path>& files,
                                      const std::vector<std::string>& serials, std::vector<std::string>* skipped) {
  std::map<std::string, const RigCamera*> by_serial;
  for (const auto& c : cams) by_serial[c.serial] = &c;
  std::vector<Photo> photos;
  auto skip = [&](const std::string& why) {
    if (skipped) skipped->push_back(why);
  };
  for (size_t i = 0; i < files.size() && i < serials.size(); ++i) {
    auto it = by_serial.find(serials[i]);
    if (it == by_serial.end()) {
      skip(fmt::format("{}: no calibration for camera {}", files[i].string(), serials[i]));
      continue;
    }
    auto bytes = ReadFile(files[i]);
    if (!bytes.ok()) {
      skip(fmt::format("{}: {}", files[i].string(), bytes.error().ToString()));
      continue;
    }
    Photo p;
    auto rgb = DecodeJpegRgb(*bytes, &p.width, &p.height);
    if (!rgb.ok()) {
      skip(fmt::format("{}: {}", files[i].string(), rgb.error().ToString()));
      continue;
    }
    p.rgb = std::move(*rgb);
    const RigCamera& c = *it->second;
    p.camera = c.width == p.width ? c : c.Scaled(double(p.width) / c.width);
    photos.push_back(std::move(p));
  }
  if (photos.empty()) return MakeError(ErrorCode::kNotFound, fmt::format("none of {} photos is usable", files.size()));
  return photos;
}

}  // namespace facerig
