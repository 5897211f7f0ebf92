#include "hw_sim/face/dense_mesh.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <limits>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "common/base/parallel.h"

namespace facerig::sim {
namespace {

uint64_t EdgeKey(int a, int b) {
  if (a > b) std::swap(a, b);
  return (static_cast<uint64_t>(a) << 32) | static_cast<uint32_t>(b);
}

// Where the line p + t n meets triangle (a, b, c): barycentrics and t, or false when it is parallel.
bool LineTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& n, const Eigen::Vector3d& a,
                  const Eigen::Vector3d& b, const Eigen::Vector3d& c, Eigen::Vector3d* bary, double* t) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a, h = n.cross(e2);
  const double det = e1.dot(h);
  if (std::abs(det) < 1e-12) return false;
  const Eigen::Vector3d s = p - a, q = s.cross(e1);
  const double u = s.dot(h) / det, w = n.dot(q) / det;
  *t = e2.dot(q) / det;
  *bary = Eigen::Vector3d(1 - u - w, u, w);
  return true;
}

// DenseMesh::model_triangle / model_bary: per model vertex, the triangle of the subdivided mesh (P, F)
// that its control normal meets nearest to the control vertex, searched over the triangles within
// 2^levels / 2 + 3 rings of the vertex's own subdivided position (Loop slides it by up to about a third
// of a control edge, a few of the last level's edges). Where none is met (the line leaves past the
// skin's edge: lids, lips) the triangle it passes closest to, the point clamped onto it; a vertex with
// no normal keeps its own subdivided position.
void LocateModelVertices(const Eigen::MatrixXd& base_mm, const std::unordered_map<int, int>& vmap,
                         const std::vector<std::array<int, 3>>& F0, const std::vector<Eigen::Vector3d>& P,
                         const std::vector<std::array<int, 3>>& F, int levels, DenseMesh* d) {
  const int nv = static_cast<int>(d->from_model.size());
  d->model_triangle.assign(nv, -1);
  d->model_bary = Eigen::MatrixXd::Zero(nv, 3);
  // Control normals (area-weighted), compacted ids.
  std::vector<Eigen::Vector3d> normal(vmap.size(), Eigen::Vector3d::Zero());
  std::vector<Eigen::Vector3d> control(vmap.size());
  for (const auto& [v, i] : vmap) control[i] = base_mm.row(v).transpose();
  for (const auto& t : F0) {
    const Eigen::Vector3d a = (control[t[1]] - control[t[0]]).cross(control[t[2]] - control[t[0]]);
    for (int k = 0; k < 3; ++k) normal[t[k]] += a;
  }
  std::vector<std::vector<int>> incident(P.size());
  for (size_t f = 0; f < F.size(); ++f)
    for (int k = 0; k < 3; ++k) incident[F[f][k]].push_back(static_cast<int>(f));
  const int rings = (1 << levels) / 2 + 3;
  std::vector<std::pair<int, int>> ids(vmap.begin(), vmap.end());
  ParallelFor(static_cast<int>(ids.size()), [&](int k) {
    const auto [v, i] = ids[k];
    // Fallback: the vertex's own subdivided position.
    if (!incident[i].empty()) {
      const int f = incident[i][0];
      d->model_triangle[v] = f;
      for (int c = 0; c < 3; ++c) d->model_bary(v, c) = F[f][c] == i ? 1.0 : 0.0;
    }
    if (normal[i].squaredNorm() == 0) return;
    const Eigen::Vector3d p = control[i], n = normal[i].normalized();
    std::vector<int> frontier{i}, tris;
    std::unordered_set<int> seen_v{i}, seen_t;
    for (int r = 0; r < rings && !frontier.empty(); ++r) {
      std::vector<int> next;
      for (int u : frontier) {
        for (int f : incident[u]) {
          if (!seen_t.insert(f).second) continue;
          tris.push_back(f);
          for (int c = 0; c < 3; ++c)
            if (seen_v.insert(F[f][c]).second) next.push_back(F[f][c]);
        }
      }
      frontier.swap(next);
    }
    double best = std::numeric_limits<double>::infinity(), nearest = -std::numeric_limits<double>::infinity();
    int near_f = -1;
    Eigen::Vector3d near_b;
    for (int f : tris) {
      Eigen::Vector3d b;
      double t = 0;
      if (!LineTriangle(p, n, P[F[f][0]], P[F[f][1]], P[F[f][2]], &b, &t)) continue;
      if (b.minCoeff() < -1e-9) {
        // Not met: remember the triangle the line passes closest to (a boundary: lids, lips).
        if (std::abs(t) < 3 && b.minCoeff() > nearest) {
          nearest = b.minCoeff();
          near_f = f;
          near_b = b;
        }
        continue;
      }
      if (std::abs(t) < best) {
        best = std::abs(t);
        d->model_triangle[v] = f;
        d->model_bary.row(v) = b.transpose() / b.sum();
      }
    }
    if (best == std::numeric_limits<double>::infinity() && near_f >= 0) {
      near_b = near_b.cwiseMax(0.0);
      d->model_triangle[v] = near_f;
      d->model_bary.row(v) = near_b.transpose() / near_b.sum();
    }
  });
}

}  // namespace

Eigen::RowVector3d DenseMesh::AtModelVertex(const Eigen::MatrixXd& P, int v) const {
  const int f = model_triangle[v];
  return model_bary(v, 0) * P.row(triangles(f, 0)) + model_bary(v, 1) * P.row(triangles(f, 1)) +
         model_bary(v, 2) * P.row(triangles(f, 2));
}

Eigen::MatrixXd VertexNormals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  Eigen::MatrixXd N = Eigen::MatrixXd::Zero(V.rows(), 3);
  for (int f = 0; f < F.rows(); ++f) {
    Eigen::Vector3d p0 = V.row(F(f, 0)), p1 = V.row(F(f, 1)), p2 = V.row(F(f, 2));
    Eigen::Vector3d n = (p1 - p0).cross(p2 - p0);  // length = 2 * area
    for (int k = 0; k < 3; ++k) N.row(F(f, k)) += n.transpose();
  }
  for (int i = 0; i < N.rows(); ++i) {
    double l = N.row(i).norm();
    if (l > 0) N.row(i) /= l;
  }
  return N;
}

DenseMesh Subdivide(const IctModel& m, const Eigen::MatrixXd& base_mm, const std::vector<int>& tris, int levels) {
  // Compact the used vertices and UVs.
  std::unordered_map<int, int> vmap, tmap;
  std::vector<Eigen::Vector3d> P;
  std::vector<Eigen::Vector2d> T;
  std::vector<std::array<int, 3>> F, FT;
  for (int f : tris) {
    std::array<int, 3> a, b;
    for (int k = 0; k < 3; ++k) {
      int v = m.triangles(f, k), t = m.triangle_uvs(f, k);
      auto [it, ins] = vmap.emplace(v, static_cast<int>(P.size()));
      if (ins) P.push_back(base_mm.row(v).transpose());
      auto [jt, jins] = tmap.emplace(t, static_cast<int>(T.size()));
      if (jins) T.push_back(m.uvs.row(t).transpose());
      a[k] = it->second;
      b[k] = jt->second;
    }
    F.push_back(a);
    FT.push_back(b);
  }
  const std::vector<std::array<int, 3>> F0 = F;  // the control mesh (compacted ids)
  for (int l = 0; l < levels; ++l) {
    // Loop's rules on the position mesh (UVs are split at midpoints): edge points 3/8 (a + b) +
    // 1/8 (c + d) inside, 1/2 (a + b) on the boundary; old vertices (1 - k beta) v + beta sum(ring)
    // inside (Warren's beta = 3 / (8k), 3/16 for k = 3), 3/4 v + 1/8 (b1 + b2) on the boundary.
    const size_t old_n = P.size();
    std::unordered_map<uint64_t, std::array<int, 4>> edges;  // a, b, opposite c, opposite d (-1)
    edges.reserve(F.size() * 2);
    for (const auto& t : F) {
      for (int k = 0; k < 3; ++k) {
        int a = t[k], b = t[(k + 1) % 3], c = t[(k + 2) % 3];
        auto [it, ins] = edges.emplace(EdgeKey(a, b), std::array<int, 4>{a, b, c, -1});
        if (!ins) it->second[3] = c;
      }
    }
    std::vector<Eigen::Vector3d> ring_sum(old_n, Eigen::Vector3d::Zero()), bnd_sum(old_n, Eigen::Vector3d::Zero());
    std::vector<int> valence(old_n, 0), bnd_count(old_n, 0);
    for (const auto& [key, e] : edges) {
      ring_sum[e[0]] += P[e[1]];
      ring_sum[e[1]] += P[e[0]];
      ++valence[e[0]];
      ++valence[e[1]];
      if (e[3] < 0) {
        bnd_sum[e[0]] += P[e[1]];
        bnd_sum[e[1]] += P[e[0]];
        ++bnd_count[e[0]];
        ++bnd_count[e[1]];
      }
    }
    std::vector<Eigen::Vector3d> moved(old_n);
    for (size_t v = 0; v < old_n; ++v) {
      if (bnd_count[v] == 2) {
        moved[v] = 0.75 * P[v] + 0.125 * bnd_sum[v];
      } else if (bnd_count[v] > 0 || valence[v] < 3) {
        moved[v] = P[v];  // a non-manifold corner: keep it
      } else {
        const int k = valence[v];
        const double beta = k == 3 ? 3.0 / 16.0 : 3.0 / (8.0 * k);
        moved[v] = (1 - k * beta) * P[v] + beta * ring_sum[v];
      }
    }
    std::unordered_map<uint64_t, int> pe, te;
    pe.reserve(F.size() * 2);
    te.reserve(F.size() * 2);
    auto mid_p = [&](int a, int b) {
      auto [it, ins] = pe.emplace(EdgeKey(a, b), static_cast<int>(P.size()));
      if (ins) {
        const auto& e = edges.at(EdgeKey(a, b));
        P.push_back(e[3] < 0 ? Eigen::Vector3d(0.5 * (P[a] + P[b]))
                             : Eigen::Vector3d(0.375 * (P[a] + P[b]) + 0.125 * (P[e[2]] + P[e[3]])));
      }
      return it->second;
    };
    auto mid_t = [&](int a, int b) {
      auto [it, ins] = te.emplace(EdgeKey(a, b), static_cast<int>(T.size()));
      if (ins) T.push_back(0.5 * (T[a] + T[b]));
      return it->second;
    };
    std::vector<std::array<int, 3>> F2, FT2;
    F2.reserve(F.size() * 4);
    FT2.reserve(F.size() * 4);
    for (size_t f = 0; f < F.size(); ++f) {
      auto [a, b, c] = F[f];
      auto [ta, tb, tc] = FT[f];
      int ab = mid_p(a, b), bc = mid_p(b, c), ca = mid_p(c, a);
      int tab = mid_t(ta, tb), tbc = mid_t(tb, tc), tca = mid_t(tc, ta);
      F2.push_back({a, ab, ca});
      FT2.push_back({ta, tab, tca});
      F2.push_back({ab, b, bc});
      FT2.push_back({tab, tb, tbc});
      F2.push_back({ca, bc, c});
      FT2.push_back({tca, tbc, tc});
      F2.push_back({ab, bc, ca});
      FT2.push_back({tab, tbc, tca});
    }
    F.swap(F2);
    FT.swap(FT2);
    for (size_t v = 0; v < old_n; ++v) P[v] = moved[v];
  }
  DenseMesh d;
  d.from_model.assign(m.num_vertices(), -1);
  for (const auto& [v, i] : vmap) d.from_model[v] = i;
  LocateModelVertices(base_mm, vmap, F0, P, F, levels, &d);
  d.base.resize(static_cast<int>(P.size()), 3);
  for (size_t i = 0; i < P.size(); ++i) d.base.row(static_cast<int>(i)) = P[i].transpose();
  d.uvs.resize(static_cast<int>(T.size()), 2);
  for (size_t i = 0; i < T.size(); ++i) d.uvs.row(static_cast<int>(i)) = T[i].transpose();
  d.triangles.resize(static_cast<int>(F.size()), 3);
  d.triangle_uvs.resize(static_cast<int>(F.size()), 3);
  d.vertex_uv = Eigen::MatrixXd::Constant(d.base.rows(), 2, -1);
  for (size_t f = 0; f < F.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      d.triangles(static_cast<int>(f), k) = F[f][k];
      d.triangle_uvs(static_cast<int>(f), k) = FT[f][k];
      if (d.vertex_uv(F[f][k], 0) < 0) d.vertex_uv.row(F[f][k]) = T[FT[f][k]].transpose();
    }
  }
  d.positions = d.base;
  d.displacement_mm = Eigen::VectorXd::Zero(d.base.rows());
  d.normals = VertexNormals(d.base, d.triangles);
  return d;
}

void Displace(DenseMesh* d, const DetailField& field, const std::map<std::string, double>& weights) {
  Eigen::MatrixXd n0 = VertexNormals(d->base, d->triangles);
  const int n = static_cast<int>(d->base.rows());
  ParallelFor(n, [&](int i) {
    double disp = field.TotalMm(d->vertex_uv(i, 0), d->vertex_uv(i, 1), weights);
    d->displacement_mm[i] = disp;
    d->positions.row(i) = d->base.row(i) + disp * n0.row(i);
  });
  d->normals = VertexNormals(d->positions, d->triangles);
}

}  // namespace facerig::sim
