// JPEG container checks and EXIF for camera files. rigd uses CheckJpeg to refuse a truncated or
// foreign file before it is marked verified; hw_sim uses BuildExifApp1 to write what a body writes.
//
// Only the container is parsed (markers, SOF size, APP1 EXIF IFD0/Exif IFD strings); pixels are not
// decoded, so a check of a 30 MB file costs one pass over its markers.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "common/base/result.h"

namespace facerig {

struct ExifInfo {
  std::string make;           // 0x010F
  std::string model;          // 0x0110
  std::string datetime;       // 0x0132 "YYYY:MM:DD HH:MM:SS"
  std::string body_serial;    // Exif 0xA431 BodySerialNumber
  std::string subsec;         // Exif 0x9290 SubSecTime
};

struct JpegInfo {
  int width = 0;   // from the first SOF marker, px
  int height = 0;
  bool has_exif = false;
  ExifInfo exif;
};

// Parses the marker structure of `data`: SOI first, well-formed segments up to SOS, an EOI at the end.
// kCorrupt with the reason ("truncated: no EOI marker", ...) otherwise.
Result<JpegInfo> CheckJpeg(std::string_view data);

// An APP1 segment (marker included) holding a little-endian TIFF EXIF block with the fields of `exif`.
std::string BuildExifApp1(const ExifInfo& exif);

// `jpeg` with `segment` inserted right after the SOI marker.
std::string InsertAfterSoi(std::string_view jpeg, std::string_view segment);

// An APPn (n = 15) padding segment of exactly `bytes` bytes in total (4 <= bytes <= 65537), standing in
// for maker notes and previews that make real camera files large.
std::string PaddingSegment(size_t bytes);

}  // namespace facerig
