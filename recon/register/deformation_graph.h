// A deformation graph over a triangle mesh (Sumner, Schmid, Pauly, "Embedded deformation", SIGGRAPH
// 2007): nodes sampled on the mesh about `spacing_mm` apart along the surface, each vertex bound to its
// k geodesically nearest nodes. The coarse levels of non-rigid ICP (nicp.h) solve one affine map per
// node instead of one per vertex: a vertex moves by the blend of its nodes' maps,
//   v_i' = sum_k phi_ik [v_i 1] X_k,
// with phi_ik the binding weights. Distances are geodesic (Dijkstra over the mesh's edges), so that
// nodes on the lower lip do not move the upper lip, nor an eyelid's nodes the other lid.
//
// Sampling: vertices in index order; a vertex farther than `spacing_mm` (geodesically) from every node
// so far becomes a node, and distances from it are propagated to `influence * spacing_mm`. Every vertex
// is then within spacing_mm of a node, and nodes are at least spacing_mm apart.
// Weights (Sumner et al. eq. 3): with d_1 <= ... <= d_k the distances to the vertex's k nearest nodes
// and d_max the next one's (or the propagation radius when there is none),
//   phi_ij = (1 - d_j / d_max)^2, normalised to sum 1.
// Edges: two nodes are neighbours when some vertex is bound to both.
#pragma once

#include <Eigen/Core>
#include <array>
#include <utility>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

struct DeformationGraphOptions {
  double spacing_mm = 10.0;  // node spacing along the surface, mm (> 0)
  int neighbours = 4;        // k: nodes a vertex is bound to (1..8)
  double influence = 2.5;    // propagation radius in spacings (> 1): how far a node can reach
  Status Check() const;
};

struct DeformationGraph {
  std::vector<int> nodes;  // #m template vertex ids
  // Per vertex, its nodes (indices into `nodes`) and weights, #n rows of up to k entries, weights > 0
  // summing to 1.
  std::vector<std::vector<std::pair<int, double>>> binding;
  Eigen::MatrixXi edges;  // #E by 2 node indices, i < j
  int num_nodes() const { return static_cast<int>(nodes.size()); }
};

// `V` #n by 3 (mm), `F` #f by 3. A vertex no triangle uses becomes a node of its own.
Result<DeformationGraph> BuildDeformationGraph(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                                               const DeformationGraphOptions& options);

}  // namespace facerig::recon
