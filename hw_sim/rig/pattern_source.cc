#include <turbojpeg.h>

#include <cmath>
#include <functional>
#include <vector>

#include "common/base/hash.h"
#include "common/jpeg/jpeg_file.h"
#include "hw_sim/rig/image_source.h"

namespace facerig::sim {
namespace {

uint64_t Mix(uint64_t x) { return Mix64(x); }

class PatternSource : public ImageSource {
 public:
  explicit PatternSource(uint64_t seed) : seed_(seed) {}

  Result<std::string> Capture(const Shot& shot) override {
    const int w = std::max(16, shot.width_px), h = std::max(16, shot.height_px);
    uint64_t key = Mix(seed_ ^ Mix(shot.camera + 1) ^ Mix(std::hash<std::string>{}(shot.scene.expression)) ^
                       Mix(std::hash<std::string>{}(shot.scene.subject) + 7) ^ Mix(shot.shot_number * 31 + 3));
    std::vector<unsigned char> rgb(size_t(w) * h * 3);
    const double fx = 6.28318 * (1 + key % 5) / w, fy = 6.28318 * (1 + (key >> 8) % 5) / h;
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        uint64_t n = Mix(key ^ (uint64_t(y) << 32) ^ uint64_t(x));
        double base = 128 + 60 * std::sin(fx * x + (key % 97)) * std::cos(fy * y);
        unsigned char* p = &rgb[(size_t(y) * w + x) * 3];
        for (int c = 0; c < 3; ++c) {
          double v = base * (0.8 + 0.1 * c) + double((n >> (8 * c)) & 31) - 16;
          p[c] = static_cast<unsigned char>(std::clamp(v, 0.0, 255.0));
        }
      }
    }
    tjhandle tj = tjInitCompress();
    if (!tj) return MakeError(ErrorCode::kInternal, "tjInitCompress failed");
    unsigned char* buf = nullptr;
    unsigned long size = 0;
    int rc = tjCompress2(tj, rgb.data(), w, 0, h, TJPF_RGB, &buf, &size, TJSAMP_420, 88, TJFLAG_FASTDCT);
    if (rc != 0) {
      std::string err = tjGetErrorStr2(tj);
      tjDestroy(tj);
      return MakeError(ErrorCode::kInternal, "JPEG encoding failed: " + err);
    }
    std::string jpeg(reinterpret_cast<char*>(buf), size);
    tjFree(buf);
    tjDestroy(tj);
    ExifInfo exif{"Canon", shot.model, shot.wall_time, shot.serial,
                  std::to_string((shot.exposure_ns / 1'000'000) % 1000)};
    std::string head = BuildExifApp1(exif);
    // Pad with maker-note-like segments up to the realistic size.
    while (jpeg.size() + head.size() + 4 < shot.target_bytes) {
      size_t need = shot.target_bytes - jpeg.size() - head.size();
      head += PaddingSegment(std::min<size_t>(need, 65537));
    }
    return InsertAfterSoi(jpeg, head);
  }

 private:
  uint64_t seed_;
};

}  // namespace

std::unique_ptr<ImageSource> MakePatternSource(uint64_t seed) { return std::make_unique<PatternSource>(seed); }

}  // namespace facerig::sim
