#include "recon/register/deformation_graph.h"

#include <gtest/gtest.h>

#include <cmath>

namespace facerig::recon {
namespace {

// A flat sheet, 1 mm grid, 61 by 61 mm, cut along y = 30 from x = 10 to x = 50 (a mouth): the rows
// either side of the cut are separate vertices, joined only beyond its ends.
struct Sheet {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  int Index(int x, int row) const { return row * 61 + x; }  // rows 0..30 below the cut, 31..61 above
};

Sheet MakeSheet() {
  Sheet s;
  s.V.resize(61 * 62, 3);
  for (int row = 0; row < 62; ++row) {
    const double y = row <= 30 ? row : row - 1;
    for (int x = 0; x < 61; ++x) s.V.row(s.Index(x, row)) << x, y, 0;
  }
  std::vector<Eigen::Vector3i> tris;
  for (int row = 0; row + 1 < 62; ++row) {
    for (int x = 0; x + 1 < 61; ++x) {
      if (row == 30 && x >= 10 && x < 50) continue;  // the cut
      const int a = s.Index(x, row), b = s.Index(x + 1, row), c = s.Index(x, row + 1), d = s.Index(x + 1, row + 1);
      tris.emplace_back(a, b, d);
      tris.emplace_back(a, d, c);
    }
  }
  s.F.resize(static_cast<int>(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) s.F.row(static_cast<int>(i)) = tris[i].transpose();
  return s;
}

DeformationGraphOptions SpacedAt(double spacing_mm) {
  DeformationGraphOptions o;
  o.spacing_mm = spacing_mm;
  return o;
}

TEST(DeformationGraph, CoversTheSurfaceAndBindsEveryVertex) {
  const Sheet s = MakeSheet();
  const DeformationGraphOptions o = SpacedAt(6);
  auto g = BuildDeformationGraph(s.V, s.F, o);
  ASSERT_TRUE(g.ok()) << g.error().ToString();
  // Disks of radius spacing around the nodes cover the sheet, so m >= 61^2 / (pi 6^2) = 33; disks of
  // radius spacing / (2 sqrt(2)) around them are disjoint (the separation below), so m <= (61 + 4.3)^2
  // / (pi 2.12^2) = 302.
  EXPECT_GE(g->num_nodes(), 33);
  EXPECT_LE(g->num_nodes(), 302);
  for (int i = 0; i < g->num_nodes(); ++i) {
    for (int j = i + 1; j < g->num_nodes(); ++j) {
      // Nodes are >= spacing apart along the mesh's edges. On this grid (one diagonal per square) an
      // edge path is at most sqrt(2) times the straight line (along the other diagonal), unless the
      // cut is between them.
      const double d = (s.V.row(g->nodes[i]) - s.V.row(g->nodes[j])).norm();
      if (d < o.spacing_mm / std::sqrt(2.0) - 1e-9) {
        const double yi = s.V(g->nodes[i], 1), yj = s.V(g->nodes[j], 1);
        EXPECT_TRUE((yi - 30) * (yj - 30) <= 0) << "nodes " << i << " and " << j << " are " << d << " mm apart";
      }
    }
  }
  for (int v = 0; v < s.V.rows(); ++v) {
    const auto& b = g->binding[v];
    ASSERT_FALSE(b.empty()) << v;
    EXPECT_LE(static_cast<int>(b.size()), o.neighbours);
    double sum = 0;
    for (const auto& [node, w] : b) {
      EXPECT_GT(w, 0);
      sum += w;
    }
    EXPECT_NEAR(sum, 1.0, 1e-12);
    // Its heaviest node is its nearest, within one spacing.
    const int nearest = b.front().first;
    EXPECT_LE((s.V.row(g->nodes[nearest]) - s.V.row(v)).norm(), o.spacing_mm + 1e-9) << v;
  }
  EXPECT_GT(g->edges.rows(), g->num_nodes());  // a connected sheet of nodes: more edges than nodes
}

// Across the cut, a vertex's nodes are those on its own side: the geodesic way round the cut's end is
// 20 mm and more for x in 25..35, farther than the propagation radius (2.5 x 6 = 15 mm).
TEST(DeformationGraph, DoesNotBindAcrossACut) {
  const Sheet s = MakeSheet();
  const DeformationGraphOptions o = SpacedAt(6);
  auto g = BuildDeformationGraph(s.V, s.F, o);
  ASSERT_TRUE(g.ok()) << g.error().ToString();
  int checked = 0;
  for (int row : {28, 29, 30, 31, 32, 33}) {
    for (int x = 25; x <= 35; ++x) {
      const bool below = row <= 30;
      for (const auto& [node, w] : g->binding[s.Index(x, row)]) {
        const bool node_below = g->nodes[node] < 31 * 61;
        EXPECT_EQ(node_below, below) << "vertex (" << x << ", row " << row << ") bound to node " << node;
      }
      ++checked;
    }
  }
  EXPECT_EQ(checked, 66);
}

TEST(DeformationGraph, BadOptionsAndInputAreErrors) {
  const Sheet s = MakeSheet();
  DeformationGraphOptions o;
  o.spacing_mm = 0;
  EXPECT_FALSE(BuildDeformationGraph(s.V, s.F, o).ok());
  o = DeformationGraphOptions();
  o.neighbours = 0;
  EXPECT_FALSE(BuildDeformationGraph(s.V, s.F, o).ok());
  o = DeformationGraphOptions();
  o.influence = 1;
  EXPECT_FALSE(BuildDeformationGraph(s.V, s.F, o).ok());
  Eigen::MatrixXi bad = s.F;
  bad(0, 0) = static_cast<int>(s.V.rows());
  EXPECT_FALSE(BuildDeformationGraph(s.V, bad, DeformationGraphOptions()).ok());
}

// A vertex no triangle uses is its own node, bound to itself alone.
TEST(DeformationGraph, AnIsolatedVertexIsItsOwnNode) {
  Sheet s = MakeSheet();
  s.V.conservativeResize(s.V.rows() + 1, 3);
  s.V.row(s.V.rows() - 1) << 100, 100, 100;
  auto g = BuildDeformationGraph(s.V, s.F, DeformationGraphOptions());
  ASSERT_TRUE(g.ok());
  const int v = static_cast<int>(s.V.rows()) - 1;
  ASSERT_EQ(g->binding[v].size(), 1u);
  EXPECT_EQ(g->nodes[g->binding[v][0].first], v);
  EXPECT_DOUBLE_EQ(g->binding[v][0].second, 1.0);
}

}  // namespace
}  // namespace facerig::recon
