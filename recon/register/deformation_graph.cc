#include "recon/register/deformation_graph.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>
#include <set>

#include "recon/geom/topology.h"

namespace facerig::recon {

Status DeformationGraphOptions::Check() const {
  if (!(spacing_mm > 0) || !std::isfinite(spacing_mm)) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation graph: spacing_mm must be > 0");
  }
  if (neighbours < 1 || neighbours > 8) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation graph: neighbours must be in 1..8");
  }
  if (!(influence > 1) || !std::isfinite(influence)) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation graph: influence must be > 1 (spacings)");
  }
  return OkStatus();
}

Result<DeformationGraph> BuildDeformationGraph(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                                               const DeformationGraphOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  const int n = static_cast<int>(V.rows());
  if (V.cols() != 3 || (F.rows() > 0 && F.cols() != 3)) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation graph: V must be #n by 3 and F #f by 3");
  }
  if (F.size() > 0 && (F.minCoeff() < 0 || F.maxCoeff() >= n)) {
    return MakeError(ErrorCode::kInvalidArgument, "deformation graph: a triangle names a vertex out of range");
  }
  // Adjacency with edge lengths.
  const Eigen::MatrixXi E = UniqueEdges(F);
  std::vector<std::vector<std::pair<int, double>>> adj(n);
  for (int e = 0; e < E.rows(); ++e) {
    const int a = E(e, 0), b = E(e, 1);
    const double l = (V.row(a) - V.row(b)).norm();
    adj[a].emplace_back(b, l);
    adj[b].emplace_back(a, l);
  }
  const double radius = o.influence * o.spacing_mm;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> best(n, inf);                           // distance to the nearest node so far
  std::vector<std::vector<std::pair<double, int>>> found(n);  // (distance, node index) within radius
  std::vector<double> dist(n, inf);
  std::vector<int> touched;
  DeformationGraph g;
  using Item = std::pair<double, int>;
  for (int v = 0; v < n; ++v) {
    if (best[v] < o.spacing_mm) continue;
    const int node = g.num_nodes();
    g.nodes.push_back(v);
    // Dijkstra from v, bounded by the radius.
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> q;
    dist[v] = 0;
    touched.push_back(v);
    q.emplace(0.0, v);
    while (!q.empty()) {
      const auto [d, u] = q.top();
      q.pop();
      if (d > dist[u]) continue;
      found[u].emplace_back(d, node);
      best[u] = std::min(best[u], d);
      for (const auto& [w, l] : adj[u]) {
        const double nd = d + l;
        if (nd < dist[w] && nd <= radius) {
          if (dist[w] == inf) touched.push_back(w);
          dist[w] = nd;
          q.emplace(nd, w);
        }
      }
    }
    for (int t : touched) dist[t] = inf;
    touched.clear();
  }
  // Bindings: the k nearest nodes, weighted against the next one.
  const int k = o.neighbours;
  g.binding.resize(n);
  std::set<std::pair<int, int>> edges;
  for (int v = 0; v < n; ++v) {
    auto& f = found[v];  // never empty: every vertex is a node or within spacing_mm of one
    std::sort(f.begin(), f.end());
    const int used = std::min<int>(k, static_cast<int>(f.size()));
    const double dmax = static_cast<int>(f.size()) > k ? f[k].first : radius;
    double sum = 0;
    for (int j = 0; j < used; ++j) {
      const double w = std::pow(1 - f[j].first / dmax, 2);
      if (w > 0) {
        g.binding[v].emplace_back(f[j].second, w);
        sum += w;
      }
    }
    if (g.binding[v].empty() || !(sum > 0)) {  // every one of the k at d_max: equal weights
      g.binding[v].clear();
      for (int j = 0; j < used; ++j) g.binding[v].emplace_back(f[j].second, 1.0);
      sum = used;
    }
    for (auto& [node, w] : g.binding[v]) w /= sum;
    for (size_t a = 0; a < g.binding[v].size(); ++a) {
      for (size_t b = a + 1; b < g.binding[v].size(); ++b) {
        const int i = g.binding[v][a].first, j = g.binding[v][b].first;
        edges.emplace(std::min(i, j), std::max(i, j));
      }
    }
  }
  g.edges.resize(static_cast<int>(edges.size()), 2);
  int e = 0;
  for (const auto& [i, j] : edges) {
    g.edges(e, 0) = i;
    g.edges(e, 1) = j;
    ++e;
  }
  return g;
}

}  // namespace facerig::recon
