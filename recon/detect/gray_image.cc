#include "recon/detect/gray_image.h"

#include <algorithm>
#include <cmath>

namespace facerig::recon {

GrayImage ToGray(const std::vector<uint8_t>& rgb, int width, int height) {
  GrayImage g{width, height, std::vector<uint8_t>(static_cast<size_t>(width) * height)};
  for (size_t i = 0; i < g.pixels.size(); ++i) {
    const uint8_t* p = &rgb[3 * i];
    g.pixels[i] = static_cast<uint8_t>((299 * p[0] + 587 * p[1] + 114 * p[2] + 500) / 1000);
  }
  return g;
}

namespace {
double Bilinear(const GrayImage& s, double x, double y) {  // centre convention
  x = std::clamp(x, 0.0, s.width - 1.0);
  y = std::clamp(y, 0.0, s.height - 1.0);
  const int x0 = std::min(static_cast<int>(x), s.width - 2 < 0 ? 0 : s.width - 2);
  const int y0 = std::min(static_cast<int>(y), s.height - 2 < 0 ? 0 : s.height - 2);
  const int x1 = std::min(x0 + 1, s.width - 1), y1 = std::min(y0 + 1, s.height - 1);
  const double fx = x - x0, fy = y - y0;
  return (1 - fy) * ((1 - fx) * s.At(x0, y0) + fx * s.At(x1, y0)) + fy * ((1 - fx) * s.At(x0, y1) + fx * s.At(x1, y1));
}
}  // namespace

GrayImage Resample(const GrayImage& src, const Eigen::Vector2d& origin, double scale, int width, int height) {
  GrayImage d{width, height, std::vector<uint8_t>(static_cast<size_t>(width) * height)};
  // Shrinking by k > 2: average a k x k grid of bilinear samples per output pixel.
  const int k = scale < 0.5 ? static_cast<int>(std::ceil(1.0 / scale)) : 1;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      double sum = 0;
      for (int j = 0; j < k; ++j) {
        for (int i = 0; i < k; ++i) {
          const double xs = origin.x() + (x + (i + 0.5) / k) / scale - 0.5;
          const double ys = origin.y() + (y + (j + 0.5) / k) / scale - 0.5;
          sum += Bilinear(src, xs, ys);
        }
      }
      d.pixels[static_cast<size_t>(y) * width + x] = static_cast<uint8_t>(std::lround(sum / (k * k)));
    }
  }
  return d;
}

}  // namespace facerig::recon
