#include "recon/geom/subdivide.h"

#include <array>
#include <unordered_map>

namespace facerig::recon {

namespace {
// Splits every edge of (F, #n rows of `rows`) once; returns the new faces and appends midpoints.
Eigen::MatrixXi SplitOnce(const Eigen::MatrixXi& F, std::vector<Eigen::MatrixXd*> data) {
  const int n = static_cast<int>(data[0]->rows());
  std::unordered_map<long long, int> mid;
  std::vector<std::pair<int, int>> edges;
  auto midpoint = [&](int a, int b) {
    long long key = static_cast<long long>(std::min(a, b)) * (1LL << 32) + std::max(a, b);
    auto [it, fresh] = mid.emplace(key, n + static_cast<int>(edges.size()));
    if (fresh) edges.emplace_back(a, b);
    return it->second;
  };
  Eigen::MatrixXi out(4 * F.rows(), 3);
  for (int f = 0; f < F.rows(); ++f) {
    int a = F(f, 0), b = F(f, 1), c = F(f, 2);
    int ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
    out.row(4 * f) << a, ab, ca;
    out.row(4 * f + 1) << ab, b, bc;
    out.row(4 * f + 2) << ca, bc, c;
    out.row(4 * f + 3) << ab, bc, ca;
  }
  for (Eigen::MatrixXd* d : data) {
    Eigen::MatrixXd grown(n + edges.size(), d->cols());
    grown.topRows(n) = *d;
    for (size_t e = 0; e < edges.size(); ++e) grown.row(n + e) = 0.5 * (d->row(edges[e].first) + d->row(edges[e].second));
    *d = std::move(grown);
  }
  return out;
}

// Loop's positions for the mesh (V, F) split by SplitOnce into (Vs, Fs): old vertices are the first
// #V rows of Vs, edge points follow in SplitOnce's order.
void LoopPositions(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, Eigen::MatrixXd* Vs) {
  const int n = static_cast<int>(V.rows());
  std::unordered_map<long long, std::array<int, 4>> edges;  // a, b, opposite c, d (-1 on boundary)
  std::vector<long long> order;
  for (int f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      int a = F(f, k), b = F(f, (k + 1) % 3), c = F(f, (k + 2) % 3);
      long long key = static_cast<long long>(std::min(a, b)) * (1LL << 32) + std::max(a, b);
      auto [it, fresh] = edges.emplace(key, std::array<int, 4>{a, b, c, -1});
      if (fresh) order.push_back(key);
      else it->second[3] = c;
    }
  }
  Eigen::MatrixXd ring = Eigen::MatrixXd::Zero(n, 3), bnd = Eigen::MatrixXd::Zero(n, 3);
  std::vector<int> valence(n, 0), nb(n, 0);
  for (const auto& [key, e] : edges) {
    ring.row(e[0]) += V.row(e[1]);
    ring.row(e[1]) += V.row(e[0]);
    ++valence[e[0]];
    ++valence[e[1]];
    if (e[3] < 0) {
      bnd.row(e[0]) += V.row(e[1]);
      bnd.row(e[1]) += V.row(e[0]);
      ++nb[e[0]];
      ++nb[e[1]];
    }
  }
  for (int v = 0; v < n; ++v) {
    if (nb[v] == 2) {
      Vs->row(v) = 0.75 * V.row(v) + 0.125 * bnd.row(v);
    } else if (nb[v] > 0 || valence[v] < 3) {
      Vs->row(v) = V.row(v);  // corners and non-manifold vertices stay
    } else {
      const int k = valence[v];
      const double beta = k == 3 ? 3.0 / 16.0 : 3.0 / (8.0 * k);
      Vs->row(v) = (1 - k * beta) * V.row(v) + beta * ring.row(v);
    }
  }
  // SplitOnce numbers edge points in first-seen order over faces and corners (a, b), (b, c), (c, a),
  // which is the order above.
  for (size_t i = 0; i < order.size(); ++i) {
    const auto& e = edges.at(order[i]);
    Vs->row(n + i) = e[3] < 0 ? Eigen::RowVector3d(0.5 * (V.row(e[0]) + V.row(e[1])))
                              : Eigen::RowVector3d(0.375 * (V.row(e[0]) + V.row(e[1])) + 0.125 * (V.row(e[2]) + V.row(e[3])));
  }
}

// Butterfly edge points for (V, F) split by SplitOnce: old vertices stay; an interior edge (a, b) with
// opposite vertices c, d and wing vertices e..h (opposite the edges ac, bc, ad, bd) gets
// 1/2 (a + b) + 1/8 (c + d) - 1/16 (e + f + g + h); edges without a full stencil take the midpoint.
void ButterflyPositions(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, Eigen::MatrixXd* Vs) {
  const int n = static_cast<int>(V.rows());
  auto key = [](int a, int b) { return static_cast<long long>(std::min(a, b)) * (1LL << 32) + std::max(a, b); };
  std::unordered_map<long long, std::array<int, 2>> opp;  // edge -> opposite vertices (-1 if none)
  std::vector<long long> order;
  for (int f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      int a = F(f, k), b = F(f, (k + 1) % 3), c = F(f, (k + 2) % 3);
      auto [it, fresh] = opp.emplace(key(a, b), std::array<int, 2>{c, -1});
      if (fresh) order.push_back(key(a, b));
      else it->second[1] = c;
    }
  }
  auto other = [&](int a, int b, int not_this) {  // the vertex opposite edge ab that is not `not_this`
    auto it = opp.find(key(a, b));
    if (it == opp.end()) return -1;
    return it->second[0] == not_this ? it->second[1] : it->second[0];
  };
  Vs->topRows(n) = V;
  for (size_t i = 0; i < order.size(); ++i) {
    int a = static_cast<int>(order[i] >> 32), b = static_cast<int>(order[i] & 0xffffffffLL);
    const auto& o = opp.at(order[i]);
    int c = o[0], d = o[1];
    Eigen::RowVector3d p = 0.5 * (V.row(a) + V.row(b));
    if (d >= 0) {
      int e = other(a, c, b), f = other(b, c, a), g = other(a, d, b), h = other(b, d, a);
      if (e >= 0 && f >= 0 && g >= 0 && h >= 0) {
        p += 0.125 * (V.row(c) + V.row(d)) - 0.0625 * (V.row(e) + V.row(f) + V.row(g) + V.row(h));
      }
    }
    Vs->row(n + i) = p;
  }
}

enum class Scheme { kMidpoint, kLoop, kButterfly };

Mesh Subdivide(const Mesh& mesh, int levels, std::vector<Eigen::MatrixXd>* attributes, Scheme scheme) {
  Mesh m = mesh;
  const bool uv = mesh.has_uv();
  for (int l = 0; l < levels; ++l) {
    Eigen::MatrixXd V0 = scheme != Scheme::kMidpoint ? m.V : Eigen::MatrixXd();
    std::vector<Eigen::MatrixXd*> pos{&m.V};
    if (attributes) {
      for (auto& a : *attributes) pos.push_back(&a);
    }
    Eigen::MatrixXi F = SplitOnce(m.F, pos);
    if (scheme == Scheme::kLoop) LoopPositions(V0, m.F, &m.V);
    if (scheme == Scheme::kButterfly) ButterflyPositions(V0, m.F, &m.V);
    if (uv) m.FUV = SplitOnce(m.FUV, {&m.UV});
    m.F = std::move(F);
  }
  return m;
}
}  // namespace

Mesh SubdivideMidpoint(const Mesh& mesh, int levels, std::vector<Eigen::MatrixXd>* attributes) {
  return Subdivide(mesh, levels, attributes, Scheme::kMidpoint);
}

Mesh SubdivideLoop(const Mesh& mesh, int levels, std::vector<Eigen::MatrixXd>* attributes) {
  return Subdivide(mesh, levels, attributes, Scheme::kLoop);
}

Mesh SubdivideButterfly(const Mesh& mesh, int levels, std::vector<Eigen::MatrixXd>* attributes) {
  return Subdivide(mesh, levels, attributes, Scheme::kButterfly);
}

}  // namespace facerig::recon
