// Per-vertex quantities and neighbourhoods of a triangle mesh (V #V by 3, F #F by 3), used by
// registration, displacement maps and reports.
#pragma once

#include <Eigen/Core>

#include <vector>

namespace facerig::recon {

// Area-weighted unit vertex normals, #V by 3 (zero rows for unreferenced vertices).
Eigen::MatrixXd VertexNormals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);
// Unit face normals, #F by 3 (counter-clockwise corners face the viewer).
Eigen::MatrixXd FaceNormals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

// Undirected edges (i < j), each once, #E by 2.
Eigen::MatrixXi UniqueEdges(const Eigen::MatrixXi& F);
// 1 for vertices on an edge used by exactly one face, else 0; size #V.
std::vector<char> BoundaryVertices(int num_vertices, const Eigen::MatrixXi& F);
// Vertex -> neighbouring vertices (one ring).
std::vector<std::vector<int>> VertexNeighbours(int num_vertices, const Eigen::MatrixXi& F);
// Triangle -> the triangle across each of its edges, #F by 3: entry (f, k) is across the edge
// opposite corner k (corners k+1, k+2), -1 on a boundary or a non-manifold edge (used 3+ times).
Eigen::MatrixXi TriangleAdjacency(const Eigen::MatrixXi& F);
// Mean edge length (mesh units).
double MeanEdgeLength(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

struct SmoothOptions {
  double scale_mm = 3.0;   // Gaussian-like width: features narrower than about this are removed
  int threads = 0;         // 0 = all cores
};
// Laplacian smoothing (explicit diffusion with the uniform umbrella operator, step 1/2) of per-vertex
// values `X` (#V by k, any k: heights, colours, positions) over the mesh (V, F). Each step spreads by
// about half an edge length squared, so steps = ceil(2 (scale_mm / mean_edge)^2). Boundary values stay
// fixed. (On positions this shrinks curved surfaces; recon smooths heights over a base instead.)
Eigen::MatrixXd SmoothField(const Eigen::MatrixXd& X, const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                            const SmoothOptions& options);

}  // namespace facerig::recon
