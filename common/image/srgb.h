// The sRGB transfer curve (IEC 61966-2-1), values in [0, 1]: what the photos' 8-bit values encode
// and how linear light is encoded for them.
#pragma once

#include <algorithm>
#include <cmath>

namespace facerig {

inline double LinearToSrgb(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1 / 2.4) - 0.055;
}

inline double SrgbToLinear(double e) {
  e = std::clamp(e, 0.0, 1.0);
  return e <= 0.04045 ? e / 12.92 : std::pow((e + 0.055) / 1.055, 2.4);
}

}  // namespace facerig
