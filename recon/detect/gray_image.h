// 8-bit grey images for the 2D face detector, and the resampling that puts a face into the
// detector's and the shape predictor's working frames.
// Pixel convention as RigCamera: (0, 0) is the top-left corner of the top-left pixel, whose centre
// is (0.5, 0.5).
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace facerig::recon {

struct GrayImage {
  int width = 0, height = 0;
  std::vector<uint8_t> pixels;  // row-major
  uint8_t At(int x, int y) const { return pixels[static_cast<size_t>(y) * width + x]; }
};

// Rec. 601 luma of row-major RGB8.
GrayImage ToGray(const std::vector<uint8_t>& rgb, int width, int height);

// The image of `src` under x_src = origin + x_dst / scale (corner convention; `scale` > 0 is
// dst pixels per src pixel), `width` x `height` pixels, bilinear (area-averaged when shrinking by
// more than 2), edge pixels repeated outside `src`.
GrayImage Resample(const GrayImage& src, const Eigen::Vector2d& origin, double scale, int width, int height);

}  // namespace facerig::recon
