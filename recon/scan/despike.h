// Spike removal: scan vertices that stand off the surface their neighbours define
// (multi-view-stereo outliers, dust, a stray depth sample) and the triangles that use them.
// Registration rejects such points by distance anyway, but a displacement map would read every
// spike as skin detail.
//
// For vertex i with one-ring neighbours N(i), unit normal n_i (area-weighted) and ring size l_i =
// mean_k |x_k - m_i| (mm; the ring's own spread, whatever x_i is), with m_i the ring's median:
//   o_i = n_i . (x_i - m_i),  m_i = median_{k in N(i)} x_k  (per component: robust to a spike)
// and i is a spike when |o_i| > max(min_offset_mm, edge_ratio * l_i, mad_factor * 1.4826 median|o|)
// (a robust sd of the offsets). The edge term keeps coarse meshes' curved regions (o ~ curvature *
// l^2 / 2, far below l), the last term keeps noisy scans' noise; a 2 mm spike on a 0.5 mm-spaced
// scan is 4 ring sizes tall.
#pragma once

#include <vector>

#include "common/base/result.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {

struct DespikeOptions {
  double min_offset_mm = 0.5;  // never a spike below this offset from the neighbours (mm)
  double edge_ratio = 1.0;     // ... nor below this many ring sizes l_i
  double mad_factor = 10.0;    // ... nor below this many robust sds of all offsets (1.4826 median|o|)
  Status Check() const;
};

struct DespikeResult {
  Mesh mesh;                // the scan without the spike triangles (vertices kept, unreferenced)
  std::vector<int> spikes;  // vertex ids found
  int triangles_removed = 0;
};

// Finds the spikes of `scan` (mm) and drops every triangle that uses one (the rest unchanged; the
// scan is taken by value so that a loader can move it in).
Result<DespikeResult> RemoveSpikes(Mesh scan, const DespikeOptions& options = {});

}  // namespace facerig::recon
