#include "recon/dpmap/dpmap_io.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <unistd.h>

#include "common/fs/atomic_file.h"
#include "common/fs/checksum.h"
#include "common/image/image_io.h"

namespace facerig::recon {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
fs::path With(const fs::path& stem, const std::string& suffix) { return fs::path(stem.string() + suffix); }

Result<std::string> Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return MakeError(ErrorCode::kNotFound, fmt::format("{}: cannot open", p.string()));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Status WriteExr(const fs::path& path, const std::vector<float>& v, int size) {
  fs::path tmp = With(path, fmt::format(".tmp{}", getpid()));
  try {
    Imf::Header h(size, size);
    h.channels().insert("Y", Imf::Channel(Imf::FLOAT));
    h.compression() = Imf::ZIP_COMPRESSION;
    Imf::OutputFile out(tmp.c_str(), h);
    Imf::FrameBuffer fb;
    fb.insert("Y", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(const_cast<float*>(v.data())), sizeof(float),
                              sizeof(float) * size));
    out.setFrameBuffer(fb);
    out.writePixels(size);
  } catch (const std::exception& e) {
    fs::remove(tmp);
    return MakeError(ErrorCode::kIo, fmt::format("{}: EXR write failed: {}", path.string(), e.what()));
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return MakeError(ErrorCode::kIo, fmt::format("{}: {}", path.string(), ec.message()));
  return OkStatus();
}
}  // namespace

Result<std::vector<float>> ReadExr(const fs::path& path, int* size) {
  try {
    Imf::InputFile in(path.c_str());
    Imath::Box2i dw = in.header().dataWindow();
    int w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
    if (w != h) return MakeError(ErrorCode::kCorrupt, fmt::format("{}: map is not square", path.string()));
    std::vector<float> v(static_cast<size_t>(w) * h);
    Imf::FrameBuffer fb;
    fb.insert("Y", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(v.data()) - (dw.min.x + dw.min.y * w) * sizeof(float),
                              sizeof(float), sizeof(float) * w));
    in.setFrameBuffer(fb);
    in.readPixels(dw.min.y, dw.max.y);
    *size = w;
    return v;
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: unreadable EXR: {}", path.string(), e.what()));
  }
}

Status WriteDisplacementMap(const fs::path& stem, const DisplacementMap& m) {
  const size_t n = static_cast<size_t>(m.size) * m.size;
  if (m.size <= 0 || m.mm.size() != n) return MakeError(ErrorCode::kInvalidArgument, "dpmap: empty map");
  double lo = m.min_mm, hi = m.max_mm;
  if (!(hi > lo)) hi = lo + 1e-3;
  const double scale = (hi - lo) / 65535.0, offset = lo;
  std::vector<uint16_t> q(n, 0), mask(n, 0);
  for (size_t i = 0; i < n; ++i) {
    if (m.valid[i]) {
      q[i] = static_cast<uint16_t>(std::clamp(std::lround((m.mm[i] - offset) / scale), 0L, 65535L));
      mask[i] = m.filled[i] ? 32768 : 65535;
    }
  }
  FR_ASSIGN_OR_RETURN(auto png, EncodePngGray16(q, m.size, m.size));
  FR_ASSIGN_OR_RETURN(auto mpng, EncodePngGray16(mask, m.size, m.size));
  FR_RETURN_IF_ERROR(AtomicWriteFile(With(stem, ".png"), png));
  FR_RETURN_IF_ERROR(AtomicWriteFile(With(stem, "_mask.png"), mpng));
  FR_RETURN_IF_ERROR(WriteExr(With(stem, ".exr"), m.mm, m.size));
  json j{{"unit", "mm"},
         {"meaning",
          "raw scan minus Laplacian-smoothed scan (heights over the reference surface), at the hit of the TU base "
          "normal; positive outward"},
         {"size", m.size},
         {"base_levels", m.base_levels},
         {"heights_over", m.over_reference ? "reference surface" : "TU base"},
         {"scale_mm", scale},
         {"offset_mm", offset},
         {"decode", "d_mm = offset_mm + scale_mm * png_value (where the mask is non-zero)"},
         {"valid_fraction", m.valid_fraction},
         {"filled_fraction", m.filled_fraction},
         {"gap_mean_mm", m.gap_mean_mm},
         {"min_mm", m.min_mm},
         {"max_mm", m.max_mm},
         {"sha256",
          {{With(stem, ".png").filename().string(), Sha256Hex(png)},
           {With(stem, "_mask.png").filename().string(), Sha256Hex(mpng)}}}};
  return AtomicWriteFile(With(stem, ".json"), j.dump(1));
}

Result<DisplacementMap> ReadDisplacementMap(const fs::path& stem) {
  FR_ASSIGN_OR_RETURN(auto side, Slurp(With(stem, ".json")));
  json j = json::parse(side, nullptr, false);
  if (j.is_discarded() || !j.contains("scale_mm") || !j.contains("offset_mm") || !j.contains("size")) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}.json: not a displacement-map sidecar", stem.string()));
  }
  FR_ASSIGN_OR_RETURN(auto png, Slurp(With(stem, ".png")));
  FR_ASSIGN_OR_RETURN(auto mpng, Slurp(With(stem, "_mask.png")));
  if (j.contains("sha256")) {
    std::string name = With(stem, ".png").filename().string();
    if (j["sha256"].contains(name) && j["sha256"][name].get<std::string>() != Sha256Hex(png)) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: checksum does not match the sidecar", name));
    }
  }
  int w = 0, h = 0, c = 0, mw = 0, mh = 0, mc = 0;
  FR_ASSIGN_OR_RETURN(auto q, DecodePng(png, &w, &h, &c));
  FR_ASSIGN_OR_RETURN(auto mask, DecodePng(mpng, &mw, &mh, &mc));
  const int size = j["size"].get<int>();
  if (w != size || h != size || c != 1 || mw != size || mh != size || mc != 1) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: image size or format differs from the sidecar", stem.string()));
  }
  DisplacementMap m;
  m.size = size;
  const size_t n = static_cast<size_t>(size) * size;
  m.mm.assign(n, 0.f);
  m.valid.assign(n, 0);
  m.filled.assign(n, 0);
  m.covered.assign(n, 0);
  const double scale = j["scale_mm"].get<double>(), offset = j["offset_mm"].get<double>();
  for (size_t i = 0; i < n; ++i) {
    if (mask[i] == 0) continue;
    m.valid[i] = m.covered[i] = 1;
    m.filled[i] = mask[i] != 65535;
    m.mm[i] = static_cast<float>(offset + scale * q[i]);
  }
  m.base_levels = j.value("base_levels", 2);
  m.over_reference = j.value("heights_over", std::string()) == "reference surface";
  m.valid_fraction = j.value("valid_fraction", 0.0);
  m.filled_fraction = j.value("filled_fraction", 0.0);
  m.gap_mean_mm = j.value("gap_mean_mm", 0.0);
  m.min_mm = j.value("min_mm", 0.0);
  m.max_mm = j.value("max_mm", 0.0);
  return m;
}

}  // namespace facerig::recon
