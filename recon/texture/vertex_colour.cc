#include "recon/texture/vertex_colour.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"

namespace facerig::recon {
namespace fs = std::filesystem;

int VertexColours::valid_count() const {
  int n = 0;
  for (int32_t v : valid) n += v != 0;
  return n;
}

Result<VertexColours> SampleVertexColours(const Mesh& mesh, const std::vector<uint8_t>& rgb,
                                          const std::vector<char>& valid, int size) {
  if (!mesh.has_uv()) return MakeError(ErrorCode::kInvalidArgument, "vertex colours: the mesh has no UVs");
  const size_t texels = static_cast<size_t>(size) * size;
  if (size < 2 || rgb.size() != texels * 3 || valid.size() != texels) {
    return MakeError(ErrorCode::kInvalidArgument, "vertex colours: the map's arrays do not match its size");
  }
  const Eigen::Index nv = mesh.V.rows();
  const std::vector<int> uv_of = FirstCornerUvs(mesh);
  VertexColours out;
  out.rgb = Eigen::MatrixXf::Zero(nv, 3);
  out.valid.assign(static_cast<size_t>(nv), 0);
  for (Eigen::Index v = 0; v < nv; ++v) {
    const int k = uv_of[static_cast<size_t>(v)];
    if (k < 0) continue;  // on no triangle
    const double fx = mesh.UV(k, 0) * size - 0.5, fy = (1 - mesh.UV(k, 1)) * size - 0.5;
    const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
    const double ax = fx - x0, ay = fy - y0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double wsum = 0;
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        const int x = std::clamp(x0 + dx, 0, size - 1), y = std::clamp(y0 + dy, 0, size - 1);
        const size_t i = static_cast<size_t>(y) * size + x;
        if (!valid[i]) continue;
        const double w = (dx ? ax : 1 - ax) * (dy ? ay : 1 - ay);
        if (w <= 0) continue;
        sum += w * Eigen::Vector3d(rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]);
        wsum += w;
      }
    }
    if (wsum <= 1e-9) continue;
    out.rgb.row(v) = (sum / wsum).cast<float>().transpose();
    out.valid[static_cast<size_t>(v)] = 1;
  }
  return out;
}

Result<VertexColours> ReadVertexColours(const Mesh& mesh, const fs::path& stem) {
  const fs::path png = stem.string() + ".png", views_png = stem.string() + "_views.png";
  auto bytes = ReadFile(png);
  if (!bytes.ok()) return bytes.error().WithContext("vertex colours");
  int w = 0, h = 0, ch = 0;
  auto img = DecodePng(*bytes, &w, &h, &ch);
  if (!img.ok()) return img.error().WithContext(png.string());
  if (w != h || ch < 3) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: {}x{} with {} channels, not a square RGB texture map", png.string(), w, h, ch));
  }
  const size_t texels = static_cast<size_t>(w) * h;
  std::vector<uint8_t> rgb(texels * 3);
  std::vector<char> valid(texels, 0);
  for (size_t i = 0; i < texels; ++i) {
    for (int c = 0; c < 3; ++c) rgb[3 * i + c] = static_cast<uint8_t>(std::min<uint16_t>((*img)[i * ch + c], 255));
    valid[i] = rgb[3 * i] || rgb[3 * i + 1] || rgb[3 * i + 2];
  }
  if (fs::exists(views_png)) {
    auto vb = ReadFile(views_png);
    if (!vb.ok()) return vb.error().WithContext("vertex colours");
    int vw = 0, vh = 0, vc = 0;
    auto views = DecodePng(*vb, &vw, &vh, &vc);
    if (!views.ok()) return views.error().WithContext(views_png.string());
    if (vw != w || vh != h || vc != 1) {
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("{}: not a {}x{} one-channel views map", views_png.string(), w, h));
    }
    // Seen by a camera, or filled next to seen texels (views 0 but coloured).
    for (size_t i = 0; i < texels; ++i) valid[i] = valid[i] || (*views)[i] > 0;
  }
  return SampleVertexColours(mesh, rgb, valid, w);
}

}  // namespace facerig::recon
