// Displacement maps (FaceScape supplementary B): the detail of a raw scan that its TU mesh does not
// carry, as a scalar map in the TU mesh's UV layout.
//
//   0. B = the TU mesh butterfly-subdivided base_levels times: a smooth surface through the TU
//      vertices (with the TU UVs). H = the surface heights are measured over: the reference's Loop
//      surface (register/reference_surface.h; same topology, so the same triangle and barycentrics at
//      every texel), or B itself without a reference.
//   1. Rasterise B's UVs at size^2; texel i has a point p_i on B and the interpolated normal n_i, and
//      a triangle of H (the same barycentrics).
//   2. Cast p_i + t n_i for t in [-bound, +bound] against the raw scan R (Embree, coherent packets of a
//      texel row, starting at t = -bound): x_i = the first hit, t_R,i its signed t; a hit whose normal
//      faces away from n_i (another layer) leaves the texel unmeasured.
//   3. h_i = m_i . (x_i - q_i): the hit's height over H (= t_R,i without a reference), with q_i, m_i
//      taken at x_i's foot point on H, found by walking from the texel's triangle of H across the
//      edges the foot point lies beyond: x_i lies up to the registration's tangential error (~0.3 mm,
//      about H's triangle size) away from the texel's own point on H, and a foot point clamped to the
//      texel's triangle misses H's bend at the edge by about as much as the skin detail.
//   4. S = R Laplacian-smoothed as a height field over H: the heights are splatted onto H's vertices
//      (texel barycentrics; hits on a hole's edge left out), smoothed over H (normalised:
//      smooth(h w) / smooth(w); features narrower than smooth.scale_mm removed) and read back at each
//      texel: h~_i. Smoothing heights rather than positions removes detail without the residue that
//      smoothing the geometry itself leaves at lips, nostrils and eyelids (curvature, not detail).
//   5. d_i = h_i - h~_i (mm, positive outward): the raw surface's height over the smoothed one at x_i.
//   Why a reference: B carries the TU mesh's vertex-scale normal noise (non-rigid ICP), as large as
//   the skin detail itself; H's errors are at the scale of the model's modes, which step 4 removes.
//   Texels with no hit or no smoothed height, or |d_i| > max_detail_mm (the cast found another layer:
//   lips, eyelids, ears), are invalid; invalid texels within fill_texels of valid ones are filled from
//   their neighbours (flagged), the rest stay 0 and invalid.
// The detailed surface is rebuilt as B + d n (rebuild.h); its error against R is |t_R - d| (B's
// distance from the smoothed scan, reported as gap_mean_mm) plus sampling.
#pragma once

#include <Eigen/Core>

#include <vector>

#include "common/base/result.h"
#include "recon/geom/surface_index.h"
#include "recon/geom/topology.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {

struct DpmapOptions {
  int size = 4096;              // texels per side (FaceScape: 4096)
  int base_levels = 2;          // butterfly subdivisions of the TU mesh for the base surface B
  double bound_mm = 3.0;        // ray search along the normal, both ways
  double max_detail_mm = 2.0;   // |raw - smooth| above this is a wrong-layer hit, not detail
  SmoothOptions smooth{32.0};   // the smoothed scan: scale_mm = the widest detail kept (mm); with a
                                // reference, wider keeps more of the folds while the reference's
                                // errors stay beyond it (dpmap_test measures it); it must exceed
                                // the TU mesh's edges (2-5 mm)
  int fill_texels = 16;         // fill holes up to this far from valid texels
  int threads = 0;              // 0 = all cores
  Status Check() const;
};

struct DisplacementMap {
  int size = 0;
  int base_levels = 2;          // the B it was measured from (rebuild uses the same)
  bool over_reference = false;  // heights were taken over a reference surface (else over B)
  std::vector<float> mm;        // size^2, row 0 = top (v = 1)
  std::vector<char> valid;      // size^2: measured (1) or filled (1, with filled = 1)
  std::vector<char> filled;     // size^2
  std::vector<char> covered;    // size^2: inside the UV layout
  // Statistics over covered texels.
  double valid_fraction = 0;    // measured / covered
  double filled_fraction = 0;   // filled / covered
  double gap_mean_mm = 0;       // mean |t_S| over measured texels
  double min_mm = 0, max_mm = 0;
};

// The smooth base surface B of a TU mesh (UVs kept).
Mesh BaseSurface(const Mesh& tu, int base_levels);

// `tu` needs UVs (the template's). `raw` is the scan in mm (its index, as registration built it).
// `reference`, if non-null, is the control mesh of the scan's reference surface (same topology as
// `tu`; Loop-subdivided base_levels times). `smoothed`, if non-null, receives S.
Result<DisplacementMap> ComputeDisplacement(const Mesh& tu, const SurfaceIndex& raw, const DpmapOptions& options,
                                            const Mesh* reference = nullptr, Mesh* smoothed = nullptr);
// The same, indexing `raw` first.
Result<DisplacementMap> ComputeDisplacement(const Mesh& tu, const Mesh& raw, const DpmapOptions& options,
                                            const Mesh* reference = nullptr, Mesh* smoothed = nullptr);

}  // namespace facerig::recon
