// Scans degraded the way real multi-view-stereo scans are, for testing registration before MVS lands:
// Gaussian noise along the normal, spike outliers, holes (under the chin, in the ears, the nostrils and
// eyes), crops (a cropped neck, or the face only) and non-manifold patches. Deterministic for a seed.
// Units: mm.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "common/base/result.h"
#include "recon/geom/observability.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {

struct Hole {
  Eigen::Vector3d center_mm;
  double radius_mm = 10;
};

struct DegradeOptions {
  uint64_t seed = 1;
  double noise_sd_mm = 0.05;        // along the vertex normal
  double outlier_fraction = 0.002;  // vertices pushed 2-10 mm along +-normal
  std::vector<Hole> holes;          // faces with a vertex inside a hole are removed
  std::vector<Eigen::Vector4d> crop_planes;  // each (n, d): faces with a vertex where n.x + d < 0 are removed
};

// The degraded copy of `scan` (unreferenced vertices dropped, UVs dropped). `source_vertex`, if given,
// receives for each output vertex the input vertex it came from; `outliers` the output vertices moved
// as outliers.
Mesh Degrade(const Mesh& scan, const DegradeOptions& options, std::vector<int>* source_vertex = nullptr,
             std::vector<int>* outliers = nullptr);

// FaceScape-like defects placed from the 68 landmarks (#68 by 3, mm; +y up, +z out of the face):
// a 14 mm hole under the chin, 12 mm holes in both ears, the neck cropped 70 mm below the chin.
DegradeOptions TypicalDefects(const Eigen::MatrixXd& landmarks_mm, uint64_t seed);

// The defects of a face scan in any head pose, beyond a crop (which the caller makes: where a face
// ends is the template's business): holes in both nostrils (4 mm, below the nose wings 31/35, set
// back into the face) and over both eyes (5 mm at the eye centres: the cornea does not scan), placed
// in the face's frame from the landmarks (x from the right jaw end 0 to the left 16, y up from the
// chin 8 to the brows 19/24, z out of the face); noise and outliers as DegradeOptions' defaults.
DegradeOptions FaceScanDefects(const Eigen::MatrixXd& landmarks_mm, uint64_t seed);

// Non-manifold patches as meshing leaves them: at `count` random edges of `mesh`, two extra
// triangles (a fin on each side, 0.5 mm out of the surface), so each of those edges has four faces.
// The result is not something WriteMesh writes (it refuses non-manifold meshes); write it by hand.
Mesh AddNonManifoldFins(const Mesh& mesh, int count, uint64_t seed);

// What multi-view stereo makes of the surface its cameras do not see (observability.h: seen by fewer
// than `options.min_views` of `views`): its fusion has no points there and the surface reconstruction
// (Poisson) bridges the gap, closing a nostril over its opening and the closed lips over their junction.
// Modelled as a membrane: the unseen vertices move to the harmonic interpolation of the seen ones over
// the mesh (each unseen vertex at the mean of its neighbours; an unseen part with no seen rim stays).
// Topology is kept. `capped`, if given, receives the vertices moved.
Result<Mesh> CapUnseen(const Mesh& scan, const Viewpoints& views, const ObservabilityOptions& options,
                       std::vector<int>* capped = nullptr);

}  // namespace facerig::recon
