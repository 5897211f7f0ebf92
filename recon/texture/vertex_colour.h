// Per-vertex colours of a texture map: what the bilinear model's colour part (recon/bilinear) is
// built from, one neutral texture per subject.
//
// Vertex v's colour is the map bilinearly interpolated at its UV (the first corner of the first
// triangle that uses it; a vertex on a UV seam has one UV per chart, and the charts' texels agree up
// to the seam's own texels). Texel (x, y) is centred at u = (x + 0.5) / S, v = 1 - (y + 0.5) / S
// (recon/uvmap/uv_raster.h), so the taps are the four texels around (u S - 0.5, (1 - v) S - 0.5).
// Only valid taps count (seen by a camera, or filled from such texels), their weights renormalised;
// a vertex with no valid tap is invalid. Colours stay in the map's encoding (sRGB, 0-255), RGB order.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "common/base/result.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {

struct VertexColours {
  Eigen::MatrixXf rgb;         // #V by 3, 0-255 (the map's encoding), RGB
  std::vector<int32_t> valid;  // #V, 1 where at least one tap was valid
  int valid_count() const;
};

// `rgb`: size^2 * 3 (row 0 = top); `valid`: size^2 flags. `mesh` needs UVs.
Result<VertexColours> SampleVertexColours(const Mesh& mesh, const std::vector<uint8_t>& rgb,
                                          const std::vector<char>& valid, int size);

// From a texture written by WriteTexture (texture.h): <stem>.png and, when present, <stem>_views.png.
// A texel is valid where a camera saw it or, lacking the views file, where it is not black (the
// texture stage leaves unseen texels black). Errors name the file.
Result<VertexColours> ReadVertexColours(const Mesh& mesh, const std::filesystem::path& stem);

}  // namespace facerig::recon
