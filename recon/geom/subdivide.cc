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

}  // namespace

// One Loop step as a matrix (see the header): rows = old vertices, then edge points in SplitOnce's
// first-seen order over faces and corners (a, b), (b, c), (c, a).
Eigen::SparseMatrix<double> LoopStepMatrix(const Eigen::MatrixXi& F, int n) {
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
  std::vector<std::vector<int>> ring(n), bnd(n);
  for (long long key : order) {
    const auto& e = edges.at(key);
    ring[e[0]].push_back(e[1]);
    ring[e[1]].push_back(e[0]);
    if (e[3] < 0) {
      bnd[e[0]].push_back(e[1]);
      bnd[e[1]].push_back(e[0]);
    }
  }
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(7 * n + 4 * order.size());
  for (int v = 0; v < n; ++v) {
    const int k = static_cast<int>(ring[v].size());
    if (bnd[v].size() == 2) {
      t.emplace_back(v, v, 0.75);
      for (int b : bnd[v]) t.emplace_back(v, b, 0.125);
    } else if (!bnd[v].empty() || k < 3) {
      t.emplace_back(v, v, 1.0);  // corners and non-manifold vertices stay
    } else {
      const double beta = k == 3 ? 3.0 / 16.0 : 3.0 / (8.0 * k);
      t.emplace_back(v, v, 1 - k * beta);
      for (int b : ring[v]) t.emplace_back(v, b, beta);
    }
  }
  for (size_t i = 0; i < order.size(); ++i) {
    const auto& e = edges.at(order[i]);
    const int row = n + static_cast<int>(i);
    if (e[3] < 0) {
      t.emplace_back(row, e[0], 0.5);
      t.emplace_back(row, e[1], 0.5);
    } else {
      t.emplace_back(row, e[0], 0.375);
      t.emplace_back(row, e[1], 0.375);
      t.emplace_back(row, e[2], 0.125);
      t.emplace_back(row, e[3], 0.125);
    }
  }
  Eigen::SparseMatrix<double> S(n + static_cast<int>(order.size()), n);
  S.setFromTriplets(t.begin(), t.end());
  return S;
}

int CoarseAncestor(int tri, Eigen::Vector3d* bary, int levels) {
  // SplitOnce's children of (a, b, c): (a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca); their
  // corners in the parent's barycentrics.
  static const double kCorner[4][3][3] = {{{1, 0, 0}, {.5, .5, 0}, {.5, 0, .5}},
                                          {{.5, .5, 0}, {0, 1, 0}, {0, .5, .5}},
                                          {{.5, 0, .5}, {0, .5, .5}, {0, 0, 1}},
                                          {{.5, .5, 0}, {0, .5, .5}, {.5, 0, .5}}};
  for (int l = 0; l < levels; ++l) {
    const int c = tri & 3;
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) {
      b += (*bary)[k] * Eigen::Vector3d(kCorner[c][k][0], kCorner[c][k][1], kCorner[c][k][2]);
    }
    *bary = b;
    tri >>= 2;
  }
  return tri;
}

Eigen::SparseMatrix<double> LoopVertexOperator(const Eigen::MatrixXi& F, int n, int levels) {
  Eigen::SparseMatrix<double> P(n, n);
  P.setIdentity();
  Eigen::MatrixXi Fl = F;
  for (int l = 0; l < levels; ++l) {
    const int nl = static_cast<int>(P.rows());  // vertices of level l
    Eigen::SparseMatrix<double> S = LoopStepMatrix(Fl, nl);
    P = (S * P).pruned();
    Eigen::MatrixXd none(nl, 0);  // SplitOnce numbers the new vertices from nl
    Fl = SplitOnce(Fl, {&none});
  }
  return P.topRows(n);
}

namespace {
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
    if (scheme == Scheme::kLoop) m.V = LoopStepMatrix(m.F, static_cast<int>(V0.rows())) * V0;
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
