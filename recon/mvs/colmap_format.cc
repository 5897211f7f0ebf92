#include "recon/mvs/colmap_format.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>

#include "common/fs/atomic_file.h"

namespace facerig::recon {

static_assert(sizeof(float) == 4, "COLMAP maps are float32");

std::string EncodeColmapMap(const FloatMap& map) {
  std::string out = fmt::format("{}&{}&{}&", map.width, map.height, map.channels);
  size_t header = out.size();
  out.resize(header + map.data.size() * sizeof(float));
  // x86-64 and aarch64 are little-endian, as the format is.
  std::memcpy(out.data() + header, map.data.data(), map.data.size() * sizeof(float));
  return out;
}

Result<FloatMap> DecodeColmapMap(const std::string& bytes) {
  long dims[3] = {0, 0, 0};
  size_t pos = 0;
  for (long& d : dims) {
    size_t amp = bytes.find('&', pos);
    if (amp == std::string::npos || amp == pos || amp - pos > 9)
      return MakeError(ErrorCode::kCorrupt, "COLMAP map: header is not \"W&H&C&\"");
    for (size_t i = pos; i < amp; ++i)
      if (bytes[i] < '0' || bytes[i] > '9')
        return MakeError(ErrorCode::kCorrupt, "COLMAP map: header is not \"W&H&C&\"");
    d = std::stol(bytes.substr(pos, amp - pos));
    pos = amp + 1;
  }
  if (dims[0] <= 0 || dims[1] <= 0 || (dims[2] != 1 && dims[2] != 3))
    return MakeError(ErrorCode::kCorrupt, fmt::format("COLMAP map: bad size {}x{}x{}", dims[0], dims[1], dims[2]));
  size_t n = size_t(dims[0]) * size_t(dims[1]) * size_t(dims[2]);
  if (bytes.size() - pos != n * sizeof(float))
    return MakeError(ErrorCode::kCorrupt, fmt::format("COLMAP map: header says {}x{}x{} ({} bytes) but {} bytes follow",
                                                      dims[0], dims[1], dims[2], n * 4, bytes.size() - pos));
  FloatMap m(static_cast<int>(dims[0]), static_cast<int>(dims[1]), static_cast<int>(dims[2]));
  std::memcpy(m.data.data(), bytes.data() + pos, n * sizeof(float));
  for (float v : m.data)
    if (!std::isfinite(v)) return MakeError(ErrorCode::kCorrupt, "COLMAP map: NaN or infinite value");
  return m;
}

Status WriteColmapMap(const std::filesystem::path& path, const FloatMap& map) {
  return AtomicWriteFile(path, EncodeColmapMap(map));
}

Result<FloatMap> ReadColmapMap(const std::filesystem::path& path) {
  FR_ASSIGN_OR_RETURN(std::string bytes, ReadFile(path));
  auto m = DecodeColmapMap(bytes);
  if (!m.ok()) return m.error().WithContext(path.string());
  return m;
}

Status WriteDenseModel(const std::filesystem::path& dir, const std::vector<RigCamera>& cams,
                       const std::vector<std::string>& names, const std::vector<Track>& tracks) {
  if (cams.size() != names.size())
    return MakeError(ErrorCode::kInvalidArgument, "dense model: cameras and names differ in number");
  std::string cameras = "# CAMERA_ID MODEL WIDTH HEIGHT PARAMS[] (pinhole; pixel centres at integers)\n";
  for (size_t i = 0; i < cams.size(); ++i) {
    const RigCamera& c = cams[i];
    if (c.HasDistortion())
      return MakeError(ErrorCode::kInvalidArgument, "dense model: camera " + c.name + " is not undistorted");
    cameras += fmt::format("{} PINHOLE {} {} {:.10g} {:.10g} {:.10g} {:.10g}\n", i + 1, c.width, c.height, c.fx, c.fy,
                           c.cx - 0.5, c.cy - 0.5);
  }
  // Each image's 2D points, in the order its observations appear in `tracks`.
  std::vector<std::string> points2d(cams.size());
  std::vector<int> next_index(cams.size(), 0);
  std::string points3d = "# POINT3D_ID X Y Z R G B ERROR TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
  for (size_t p = 0; p < tracks.size(); ++p) {
    const Track& t = tracks[p];
    std::string line = fmt::format("{} {:.6f} {:.6f} {:.6f} {} {} {} 0.5", p + 1, t.X.x(), t.X.y(), t.X.z(),
                                   int(t.rgb[0]), int(t.rgb[1]), int(t.rgb[2]));
    for (const auto& [img, px] : t.observations) {
      if (img < 0 || size_t(img) >= cams.size())
        return MakeError(ErrorCode::kInvalidArgument, fmt::format("dense model: track {} names image {}", p, img));
      if (!points2d[img].empty()) points2d[img] += ' ';
      points2d[img] += fmt::format("{:.3f} {:.3f} {}", px.x() - 0.5, px.y() - 0.5, p + 1);
      line += fmt::format(" {} {}", img + 1, next_index[img]++);
    }
    points3d += line + '\n';
  }
  std::string images = "# IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then POINTS2D[] as (X, Y, POINT3D_ID)\n";
  for (size_t i = 0; i < cams.size(); ++i) {
    Eigen::Quaterniond q(cams[i].R);
    q.normalize();
    const Eigen::Vector3d& t = cams[i].t;
    images += fmt::format("{} {:.12g} {:.12g} {:.12g} {:.12g} {:.10g} {:.10g} {:.10g} {} {}\n", i + 1, q.w(), q.x(),
                          q.y(), q.z(), t.x(), t.y(), t.z(), i + 1, names[i]);
    images += points2d[i] + '\n';
  }
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "cameras.txt", cameras));
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "images.txt", images));
  return AtomicWriteFile(dir / "points3D.txt", points3d);
}

}  // namespace facerig::recon
