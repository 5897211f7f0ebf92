// A subject's rig on disk (common/fs/array_file, checksummed): what `recon rig` writes and the
// bilinear model (recon/bilinear) reads.
//   arrays: "shapes" f4 [52, V, 3] mm, absolute shapes B_e = B_0 + d_e in rig order (blendshapes.h),
//           template frame; flattened, element e * 3V + 3v + c, the row the model's identity
//           unfolding takes;  "weights" f8 [m, 51] the captured expressions' fitted weights;
//           "nominal" f8 [m, 51]; "residual_mm" f8 [m, 1];
//           optional "colour_rgb" f4 [V, 3] (0-255 sRGB, RGB) and "colour_valid" i4 [V, 1]: the
//           neutral texture's colour per vertex (RigResult::colour_rgb), what the bilinear model's
//           colour part is built from.
//   meta:   format "facerig-rig", version 1, subject, expressions (m names), shape_names (52),
//           vertices, units "mm", options, seconds.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/fs/array_file.h"
#include "recon/rig/example_rig.h"

namespace facerig::recon {

struct RigFileInfo {
  std::string subject;
  int vertices = 0;
  std::vector<std::string> expressions;
};

Status WriteRigFile(const std::filesystem::path& path, const std::string& subject, const RigResult& rig,
                    const RigOptions& options);
// Reads the whole rig back (shapes into `rig->neutral` / `rig->delta`, weights, residuals).
Result<RigFileInfo> ReadRigFile(const std::filesystem::path& path, RigResult* rig);

// The element count of one rig row (52 * V * 3) and the array that holds it, for streamed reads.
inline constexpr const char* kRigShapesArray = "shapes";
inline constexpr const char* kRigColourArray = "colour_rgb";
inline constexpr const char* kRigColourValidArray = "colour_valid";

// The optional colour arrays of a rig file's contents (kCorrupt when half there or misshapen).
Result<std::pair<Eigen::MatrixXf, std::vector<int32_t>>> ReadRigColours(const ArrayFileContents& c, int vertices);

}  // namespace facerig::recon
