// 1 -> 4 subdivision of a triangle mesh, positions and UVs separately (so UV seams stay closed), with
// any per-vertex attributes (normals, ...) averaged at edge midpoints.
//   midpoint: new points lie on the original flat triangles (the same surface, sampled finer);
//   Loop: positions by Loop's rules (edge points 3/8 (a + b) + 1/8 (c + d), 1/2 (a + b) on
//     boundaries; old vertices (1 - k beta) v + beta sum(ring), beta = 3 / (8k) (3/16 for k = 3), and
//     3/4 v + 1/8 (b1 + b2) on boundaries): a smooth surface near the control mesh, as the detail
//     layer needs (no facet creases at the TU mesh's 2-5 mm edges), but shrunk towards the inside;
//   butterfly (Dyn, Levin, Gregory): interpolating, old vertices stay, edge points
//     1/2 (a + b) + 1/8 (c + d) - 1/16 (wings), midpoints where the stencil is incomplete (boundaries):
//     smooth and through the TU vertices, which lie on the scan (the displacement map's base).
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include <vector>

#include "recon/mesh/mesh.h"

namespace facerig::recon {

// Subdivides `mesh` `levels` times. `attributes` (each #V by k) are subdivided in place (midpoints).
Mesh SubdivideMidpoint(const Mesh& mesh, int levels, std::vector<Eigen::MatrixXd>* attributes = nullptr);
Mesh SubdivideLoop(const Mesh& mesh, int levels, std::vector<Eigen::MatrixXd>* attributes = nullptr);
Mesh SubdivideButterfly(const Mesh& mesh, int levels, std::vector<Eigen::MatrixXd>* attributes = nullptr);

// A point on triangle `tri` of a mesh subdivided `levels` times by any of the above (triangle f's
// children are 4f..4f+3), in its level-0 ancestor: returns the ancestor's id and rewrites `bary`
// (weights of the triangle's corners) in place.
int CoarseAncestor(int tri, Eigen::Vector3d* bary, int levels);

// One Loop step of the triangles F over n vertices as a linear map: (n + #edges) by n, rows in
// SubdivideLoop's vertex order (the n old vertices first, then the edge points).
Eigen::SparseMatrix<double> LoopStepMatrix(const Eigen::MatrixXi& F, int n);
// Where the n control vertices of F end up after `levels` Loop steps: n by n, X_moved = P X_control.
// (A control mesh's Loop surface passes through P X, not through X itself.)
Eigen::SparseMatrix<double> LoopVertexOperator(const Eigen::MatrixXi& F, int n, int levels);

}  // namespace facerig::recon
