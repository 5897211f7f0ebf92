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
// Mean edge length (mesh units).
double MeanEdgeLength(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

struct SmoothOptions {
  double scale_mm = 3.0;   // features narrower than about this are removed; sets the iteration count
  double lambda = 0.5;     // Taubin's shrink step
  double mu = -0.53;       // Taubin's inflate step (|mu| > lambda: no net shrinkage)
  int threads = 0;         // 0 = all cores
};
// Taubin lambda|mu smoothing with the uniform umbrella Laplacian. Boundary vertices stay fixed.
// Iterations: each lambda|mu pair diffuses by about one mean edge length, so
// pairs = (scale_mm / mean_edge)^2, at least 1.
Eigen::MatrixXd TaubinSmooth(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const SmoothOptions& options);

}  // namespace facerig::recon
