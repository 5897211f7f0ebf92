#include "recon/geom/topology.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cmath>

#include "common/base/parallel.h"

namespace facerig::recon {

Eigen::MatrixXd VertexNormals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  Eigen::MatrixXd N = Eigen::MatrixXd::Zero(V.rows(), 3);
  for (int f = 0; f < F.rows(); ++f) {
    Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    Eigen::Vector3d n = (b - a).cross(c - a);  // length = 2 * area
    for (int k = 0; k < 3; ++k) N.row(F(f, k)) += n.transpose();
  }
  for (int i = 0; i < N.rows(); ++i) {
    double l = N.row(i).norm();
    if (l > 0) N.row(i) /= l;
  }
  return N;
}

Eigen::MatrixXd FaceNormals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  Eigen::MatrixXd N(F.rows(), 3);
  for (int f = 0; f < F.rows(); ++f) {
    Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    Eigen::Vector3d n = (b - a).cross(c - a);
    double l = n.norm();
    N.row(f) = (l > 0 ? Eigen::Vector3d(n / l) : Eigen::Vector3d::Zero()).transpose();
  }
  return N;
}

namespace {
// Sorted (min, max, count) edge list.
std::vector<std::array<int, 3>> EdgeCounts(const Eigen::MatrixXi& F) {
  // Edges as 64-bit keys (min << 32 | max): one integer sort.
  std::vector<uint64_t> e;
  e.reserve(F.rows() * 3);
  for (int f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = static_cast<uint32_t>(F(f, k)), b = static_cast<uint32_t>(F(f, (k + 1) % 3));
      e.push_back((static_cast<uint64_t>(std::min(a, b)) << 32) | std::max(a, b));
    }
  }
  std::sort(e.begin(), e.end());
  std::vector<std::array<int, 3>> out;
  out.reserve(e.size() / 2 + 1);
  for (size_t i = 0; i < e.size();) {
    size_t j = i;
    while (j < e.size() && e[j] == e[i]) ++j;
    out.push_back({static_cast<int>(e[i] >> 32), static_cast<int>(e[i] & 0xffffffffu), static_cast<int>(j - i)});
    i = j;
  }
  return out;
}
}  // namespace

Eigen::MatrixXi UniqueEdges(const Eigen::MatrixXi& F) {
  auto c = EdgeCounts(F);
  Eigen::MatrixXi E(c.size(), 2);
  for (size_t i = 0; i < c.size(); ++i) E.row(i) << c[i][0], c[i][1];
  return E;
}

std::vector<char> BoundaryVertices(int n, const Eigen::MatrixXi& F) {
  std::vector<char> b(n, 0);
  for (const auto& e : EdgeCounts(F)) {
    if (e[2] == 1) b[e[0]] = b[e[1]] = 1;
  }
  return b;
}

std::vector<std::vector<int>> VertexNeighbours(int n, const Eigen::MatrixXi& F) {
  std::vector<std::vector<int>> nb(n);
  for (const auto& e : EdgeCounts(F)) {
    nb[e[0]].push_back(e[1]);
    nb[e[1]].push_back(e[0]);
  }
  return nb;
}

Eigen::MatrixXi TriangleAdjacency(const Eigen::MatrixXi& F) {
  // Half-edges keyed by their undirected edge, sorted: the two halves of a manifold edge are adjacent.
  struct Half {
    int64_t key;
    int face, corner;
  };
  const int64_t nv = F.size() ? F.maxCoeff() + 1 : 0;
  std::vector<Half> h;
  h.reserve(3 * F.rows());
  for (int f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int64_t a = F(f, (k + 1) % 3), b = F(f, (k + 2) % 3);
      h.push_back({std::min(a, b) * nv + std::max(a, b), f, k});
    }
  }
  std::sort(h.begin(), h.end(), [](const Half& x, const Half& y) { return x.key < y.key; });
  Eigen::MatrixXi A = Eigen::MatrixXi::Constant(F.rows(), 3, -1);
  for (size_t i = 0; i < h.size();) {
    size_t j = i;
    while (j < h.size() && h[j].key == h[i].key) ++j;
    if (j - i == 2) {
      A(h[i].face, h[i].corner) = h[i + 1].face;
      A(h[i + 1].face, h[i + 1].corner) = h[i].face;
    }
    i = j;
  }
  return A;
}

double MeanEdgeLength(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  double sum = 0;
  for (int f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k) sum += (V.row(F(f, k)) - V.row(F(f, (k + 1) % 3))).norm();
  }
  return F.rows() > 0 ? sum / (3.0 * F.rows()) : 0.0;
}

Eigen::MatrixXd SmoothField(const Eigen::MatrixXd& X0, const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                            const SmoothOptions& o) {
  const int n = static_cast<int>(V.rows());
  // One-rings and boundary from one edge count.
  std::vector<std::vector<int>> nb(n);
  std::vector<char> boundary(n, 0);
  for (const auto& e : EdgeCounts(F)) {
    nb[e[0]].push_back(e[1]);
    nb[e[1]].push_back(e[0]);
    if (e[2] == 1) boundary[e[0]] = boundary[e[1]] = 1;
  }
  double h = MeanEdgeLength(V, F);
  int steps = h > 0 ? std::max(1, static_cast<int>(std::ceil(2 * std::pow(o.scale_mm / h, 2)))) : 0;
  // Row-major copies and a CSR one-ring: no allocation inside the steps.
  const int c = static_cast<int>(X0.cols());
  std::vector<int> start(n + 1, 0), ring;
  for (int i = 0; i < n; ++i) start[i + 1] = start[i] + static_cast<int>(nb[i].size());
  ring.reserve(start[n]);
  for (int i = 0; i < n; ++i) ring.insert(ring.end(), nb[i].begin(), nb[i].end());
  std::vector<double> x(static_cast<size_t>(n) * c), y(x.size());
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < c; ++j) x[static_cast<size_t>(i) * c + j] = X0(i, j);
  }
  for (int k = 0; k < steps; ++k) {
    ParallelFor(n, [&](int i) {
      double* yi = &y[static_cast<size_t>(i) * c];
      const double* xi = &x[static_cast<size_t>(i) * c];
      const int b = start[i], e = start[i + 1];
      if (boundary[i] || b == e) {
        for (int j = 0; j < c; ++j) yi[j] = xi[j];
        return;
      }
      const double w = 0.5 / (e - b);
      for (int j = 0; j < c; ++j) yi[j] = 0.5 * xi[j];
      for (int r = b; r < e; ++r) {
        const double* xr = &x[static_cast<size_t>(ring[r]) * c];
        for (int j = 0; j < c; ++j) yi[j] += w * xr[j];
      }
    }, o.threads);
    x.swap(y);
  }
  Eigen::MatrixXd X(n, c);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < c; ++j) X(i, j) = x[static_cast<size_t>(i) * c + j];
  }
  return X;
}

}  // namespace facerig::recon
