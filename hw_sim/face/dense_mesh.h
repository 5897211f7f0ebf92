// The detailed skin surface: the skin triangles of a base mesh (ICT vertices 0..11247), subdivided
// `levels` times 1->4 (positions by Loop's rules, so the skin is smooth rather than faceted at the ICT
// mesh's 2-5 mm edges; UVs at edge midpoints, separately, so UV seams stay closed), then displaced
// along the smooth vertex normal by the ground-truth displacement:
//   X_dense = X_sub + d(uv) * n_sub,   d = DetailField::TotalMm   (mm)
// Each position vertex uses one canonical UV (its first corner's) for d, so seams do not crack.
// Loop moves the model's own vertices slightly towards the smooth surface, along their normal only
// (Loop's vertex rule would also slide them along the skin, by 0.35 mm rms on the ICT face: an offset
// of the scheme on irregular triangles, not of the face); `base.row(from_model[v])` is where ICT
// vertex v ends up, i.e. the true TU-mesh position on the skin (Scene3d::base_mm).
// Vertex counts: level 3 ~0.7 M, level 4 ~2.9 M (the full setting, >= 1 M).
#pragma once

#include <Eigen/Core>

#include <map>
#include <string>

#include "hw_sim/face/detail.h"
#include "common/ict/ict_model.h"

namespace facerig::sim {

struct DenseMesh {
  Eigen::MatrixXd positions;   // #P by 3, mm (displaced)
  Eigen::MatrixXd normals;     // #P by 3, unit, of the displaced surface
  Eigen::MatrixXd base;        // #P by 3, mm, before displacement
  Eigen::VectorXd displacement_mm;  // #P, the applied d
  Eigen::MatrixXd vertex_uv;   // #P by 2, canonical UV of each position vertex
  Eigen::MatrixXi triangles;   // #T by 3 position ids
  Eigen::MatrixXi triangle_uvs;  // #T by 3 ids into uvs
  Eigen::MatrixXd uvs;         // #U by 2
  std::vector<int> from_model; // model vertex id -> position id (-1 if not in the subdivided part)
};

// How the model's own vertices move at each level.
enum class ModelVertexRule {
  kAlongNormal,  // Loop's vertex rule, its component along the vertex normal only (the default; see above)
  kLoop,         // Loop's vertex rule as is (for comparison in tests)
};

// Subdivides the triangles `tris` of (V, model UVs) `levels` times (no displacement).
DenseMesh Subdivide(const IctModel& model, const Eigen::MatrixXd& base_mm, const std::vector<int>& tris, int levels,
                    ModelVertexRule rule = ModelVertexRule::kAlongNormal);

// Displaces `mesh` (from Subdivide) by `field` for expression `weights`, recomputing normals.
void Displace(DenseMesh* mesh, const DetailField& field, const std::map<std::string, double>& weights);

// Area-weighted vertex normals of (V, F).
Eigen::MatrixXd VertexNormals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

}  // namespace facerig::sim
