// Displacement-map files. For a map "<name>":
//   <name>.png        16-bit grey: value = round((d_mm - offset_mm) / scale_mm), 0..65535
//   <name>.json       sidecar: {"unit": "mm", "scale_mm", "offset_mm", "size", "valid_fraction",
//                     "filled_fraction", "gap_mean_mm", "min_mm", "max_mm", "sha256": {file: hex}}
//   <name>.exr        float32 single channel "Y" in mm (OpenEXR, ZIP compression)
//   <name>_mask.png   16-bit grey: 65535 measured, 32768 filled, 0 invalid or outside the layout
// Everything is written atomically; the decoded PNG is within scale_mm / 2 of the float map.
#pragma once

#include <filesystem>

#include "common/base/result.h"
#include "recon/dpmap/displacement.h"

namespace facerig::recon {

// `stem` is the path without extension ("out/dpmap" -> out/dpmap.png, ...).
Status WriteDisplacementMap(const std::filesystem::path& stem, const DisplacementMap& map);
// Reads <stem>.png + .json + _mask.png (checks sizes and checksums).
Result<DisplacementMap> ReadDisplacementMap(const std::filesystem::path& stem);
// Reads a float EXR map (single channel), e.g. to compare with the PNG.
Result<std::vector<float>> ReadExr(const std::filesystem::path& path, int* size);

}  // namespace facerig::recon
