// The detailed mesh from a TU mesh and its displacement map: the base surface B (the TU mesh butterfly-
// subdivided map.base_levels times, as the map was measured), midpoint-subdivided `levels` more times
// (new vertices stay on B), each vertex moved along B's interpolated normal by the map at its UV:
//   x = p + d(uv) n   (mm). Texels that are not valid are not used (the
// lookup is a valid-weighted bilinear; a vertex with no valid texel around it stays at p).
#pragma once

#include "common/base/result.h"
#include "recon/dpmap/displacement.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {

Result<Mesh> RebuildDetailed(const Mesh& tu, const DisplacementMap& map, int levels);

// Valid-weighted bilinear lookup at (u, v); false if no valid texel among the four.
bool SampleValid(const DisplacementMap& map, double u, double v, double* value);

}  // namespace facerig::recon
