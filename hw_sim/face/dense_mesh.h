// The detailed skin surface: the skin triangles of a base mesh (ICT vertices 0..11247), subdivided
// `levels` times 1->4 (positions by Loop's rules, so the skin is smooth rather than faceted at the ICT
// mesh's 2-5 mm edges; UVs at edge midpoints, separately, so UV seams stay closed), then displaced
// along the smooth vertex normal by the ground-truth displacement:
//   X_dense = X_sub + d(uv) * n_sub,   d = DetailField::TotalMm   (mm)
// Each position vertex uses one canonical UV (its first corner's) for d, so seams do not crack.
// The true TU-mesh position of ICT vertex v on the skin (Scene3d::base_mm) is where the control
// vertex's normal (of the base mesh) meets the subdivided surface (`model_triangle`, `model_bary`):
// the smoothing moves the skin along the normal by ~0.1 mm and no anatomy with it. Loop's own vertex
// rule also slides each control vertex along the skin towards its ring's centroid (0.34 mm rms on the
// ICT face, whose triangles are irregular, 2-5 mm), so `base.row(from_model[v])` is the scheme's
// point, not the face's.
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
  // Per model vertex: the triangle (-1 if not in the subdivided part) and barycentrics of its true TU
  // position on the subdivided surface (see above).
  std::vector<int> model_triangle;
  Eigen::MatrixXd model_bary;  // #model vertices by 3
  // P (#P by 3, per position vertex: base, positions, ...) at model vertex v's true TU position.
  Eigen::RowVector3d AtModelVertex(const Eigen::MatrixXd& P, int v) const;
};

// Subdivides the triangles `tris` of (V, model UVs) `levels` times (no displacement).
DenseMesh Subdivide(const IctModel& model, const Eigen::MatrixXd& base_mm, const std::vector<int>& tris, int levels);

// Displaces `mesh` (from Subdivide) by `field` for expression `weights`, recomputing normals.
void Displace(DenseMesh* mesh, const DetailField& field, const std::map<std::string, double>& weights);

// Area-weighted vertex normals of (V, F).
Eigen::MatrixXd VertexNormals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

}  // namespace facerig::sim
