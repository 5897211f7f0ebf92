// Writing images: 8-bit RGB and 16-bit grey PNG (libpng), RGB JPEG (libjpeg-turbo), all atomically.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig {

Result<std::string> EncodePngRgb8(const std::vector<uint8_t>& rgb, int width, int height);
Result<std::string> EncodePngGray16(const std::vector<uint16_t>& gray, int width, int height);
Result<std::string> EncodeJpegRgb(const std::vector<uint8_t>& rgb, int width, int height, int quality);
// Decodes a JPEG to RGB (for tests and the contact sheet).
Result<std::vector<uint8_t>> DecodeJpegRgb(const std::string& jpeg, int* width, int* height);
// Reads a 16-bit grey or 8-bit RGB PNG back (tests); channels = 1 (16-bit) or 3 (8-bit).
Result<std::vector<uint16_t>> DecodePng(const std::string& png, int* width, int* height, int* channels);

}  // namespace facerig
