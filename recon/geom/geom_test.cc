#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "recon/geom/subdivide.h"
#include "recon/geom/surface_index.h"
#include "recon/geom/topology.h"

namespace facerig::recon {
namespace {

// A latitude-longitude sphere of radius r (closed, poles as fans).
void Sphere(double r, int nu, int nv, Eigen::MatrixXd* V, Eigen::MatrixXi* F) {
  std::vector<Eigen::Vector3d> P{{0, r, 0}};
  for (int j = 1; j < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      double th = M_PI * j / nv, ph = 2 * M_PI * i / nu;
      P.emplace_back(r * std::sin(th) * std::cos(ph), r * std::cos(th), r * std::sin(th) * std::sin(ph));
    }
  }
  P.emplace_back(0, -r, 0);
  std::vector<Eigen::Vector3i> T;
  auto id = [&](int j, int i) { return 1 + (j - 1) * nu + (i % nu); };
  int south = static_cast<int>(P.size()) - 1;
  for (int i = 0; i < nu; ++i) {
    T.emplace_back(0, id(1, i + 1), id(1, i));
    for (int j = 1; j < nv - 1; ++j) {
      T.emplace_back(id(j, i), id(j, i + 1), id(j + 1, i));
      T.emplace_back(id(j, i + 1), id(j + 1, i + 1), id(j + 1, i));
    }
    T.emplace_back(south, id(nv - 1, i), id(nv - 1, i + 1));
  }
  V->resize(P.size(), 3);
  F->resize(T.size(), 3);
  for (size_t i = 0; i < P.size(); ++i) V->row(i) = P[i].transpose();
  for (size_t i = 0; i < T.size(); ++i) F->row(i) = T[i].transpose();
}

TEST(SurfaceIndex, ClosestPointMatchesBruteForce) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  Sphere(50, 48, 24, &V, &F);
  SurfaceIndex index(V, F);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-80, 80);
  for (int k = 0; k < 200; ++k) {
    Eigen::Vector3d q(u(rng), u(rng), u(rng));
    SurfacePoint s = index.Closest(q, 1e9);
    ASSERT_TRUE(s.found);
    double best = 1e18;
    for (int f = 0; f < F.rows(); ++f) {
      Eigen::Vector3d b;
      Eigen::Vector3d p = ClosestOnTriangle(q, V.row(F(f, 0)), V.row(F(f, 1)), V.row(F(f, 2)), &b);
      best = std::min(best, (p - q).norm());
    }
    EXPECT_NEAR(s.distance, best, 1e-3);
    EXPECT_NEAR((s.point - q).norm(), s.distance, 1e-6);
    EXPECT_NEAR(s.bary.sum(), 1.0, 1e-9);
    // The interpolated normal of a sphere points away from the centre.
    EXPECT_GT(s.normal.dot(s.point.normalized()), 0.99);
    EXPECT_FALSE(s.on_boundary);
  }
  EXPECT_FALSE(index.Closest(Eigen::Vector3d(0, 0, 0), 10).found);  // 50 mm from the surface
}

TEST(SurfaceIndex, RaysHitBothWays) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  Sphere(50, 96, 48, &V, &F);
  SurfaceIndex index(V, F);
  Eigen::Vector3d dir = Eigen::Vector3d(1, 2, 3).normalized();
  SurfacePoint out = index.Ray(Eigen::Vector3d::Zero(), dir, 0, 100);
  ASSERT_TRUE(out.found);
  EXPECT_NEAR(out.distance, 50, 0.2);
  EXPECT_FALSE(index.Ray(Eigen::Vector3d::Zero(), dir, 0, 40).found);
  // From a point 2 mm inside the surface, the nearest hit is outward (+2); from 3 mm outside along
  // the same direction, it is backwards (-3).
  SurfacePoint in = index.RayBothWays(48 * dir, dir, 10);
  ASSERT_TRUE(in.found);
  EXPECT_NEAR(in.distance, 2, 0.2);
  SurfacePoint back = index.RayBothWays(53 * dir, dir, 10);
  ASSERT_TRUE(back.found);
  EXPECT_NEAR(back.distance, -3, 0.2);
  EXPECT_FALSE(index.RayBothWays(53 * dir, dir, 2).found);
}

TEST(Topology, BoundaryAndEdges) {
  Eigen::MatrixXd V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 0, 2, 3;
  EXPECT_EQ(UniqueEdges(F).rows(), 5);
  auto b = BoundaryVertices(4, F);
  EXPECT_EQ(std::count(b.begin(), b.end(), 1), 4);
  Eigen::MatrixXd V2;
  Eigen::MatrixXi F2;
  Sphere(50, 24, 12, &V2, &F2);
  auto b2 = BoundaryVertices(static_cast<int>(V2.rows()), F2);
  EXPECT_EQ(std::count(b2.begin(), b2.end(), 1), 0);
  EXPECT_NEAR(VertexNormals(V, F).row(0).z(), 1.0, 1e-12);
}

// Across-edge neighbours: the quad's two triangles see each other across the shared diagonal only;
// on a closed sphere every entry is a triangle that shares exactly that edge, and the map is symmetric.
TEST(Topology, TriangleAdjacencyAcrossEachEdge) {
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 0, 2, 3;
  const Eigen::MatrixXi A = TriangleAdjacency(F);
  // Triangle 0's edge opposite corner 1 is (2, 0): shared with triangle 1 (opposite its corner 2).
  EXPECT_EQ(A(0, 1), 1);
  EXPECT_EQ(A(1, 2), 0);
  EXPECT_EQ((A.array() == -1).count(), 4);
  Eigen::MatrixXd V;
  Eigen::MatrixXi S;
  Sphere(50, 24, 12, &V, &S);
  const Eigen::MatrixXi B = TriangleAdjacency(S);
  ASSERT_EQ(B.rows(), S.rows());
  for (int f = 0; f < S.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int g = B(f, k);
      ASSERT_GE(g, 0);
      const int a = S(f, (k + 1) % 3), b = S(f, (k + 2) % 3);
      int shared = 0, back = 0;
      for (int j = 0; j < 3; ++j) {
        shared += S(g, j) == a || S(g, j) == b;
        back += B(g, j) == f;
      }
      EXPECT_EQ(shared, 2);
      EXPECT_EQ(back, 1);
    }
  }
  // A third triangle on one edge makes it non-manifold: no neighbour there.
  Eigen::MatrixXi N(3, 3);
  N << 0, 1, 2, 0, 2, 3, 2, 0, 4;
  EXPECT_EQ(TriangleAdjacency(N)(0, 1), -1);
}

TEST(Topology, SmoothFieldRemovesFineBumpsKeepsBroadShape) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  Sphere(50, 192, 96, &V, &F);  // ~1.6 mm edges
  // A height field: a broad wave (one period from pole to pole, ~157 mm of arc) plus per-vertex noise.
  Eigen::MatrixXd h(V.rows(), 1), broad(V.rows(), 1);
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 0.1);
  for (int i = 0; i < V.rows(); ++i) {
    broad(i, 0) = 0.5 * std::sin(M_PI * V(i, 1) / 50);
    h(i, 0) = broad(i, 0) + n(rng);
  }
  SmoothOptions o;
  o.scale_mm = 8;
  Eigen::MatrixXd s = SmoothField(h, V, F, o);
  double noise = 0, broad_err = 0;
  for (int i = 0; i < V.rows(); ++i) {
    noise += std::pow(s(i, 0) - broad(i, 0), 2);
    broad_err = std::max(broad_err, std::abs(s(i, 0) - broad(i, 0)));
  }
  EXPECT_LT(std::sqrt(noise / V.rows()), 0.03);  // the 0.1 mm noise is mostly gone
  EXPECT_LT(broad_err, 0.1);                     // the broad wave stays
}

}  // namespace
}  // namespace facerig::recon

#include "recon/geom/subdivide.h"

namespace facerig::recon {
namespace {
TEST(Subdivide, SameSurfaceFinerWithUvsAndAttributes) {
  Mesh m;
  m.V.resize(4, 3);
  m.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 1;
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 0, 2, 3;
  m.UV.resize(6, 2);  // a seam: the two triangles have their own UV corners
  m.UV << 0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0, 1;
  m.FUV.resize(2, 3);
  m.FUV << 0, 1, 2, 3, 4, 5;
  std::vector<Eigen::MatrixXd> attr{Eigen::MatrixXd::Ones(4, 1)};
  attr[0](3, 0) = 3;
  Mesh s = SubdivideMidpoint(m, 2, &attr);
  EXPECT_EQ(s.F.rows(), 32);
  EXPECT_EQ(s.V.rows(), 4 + 5 + 16);  // vertices + edge midpoints, twice
  EXPECT_TRUE(s.has_uv());
  EXPECT_EQ(s.UV.rows(), 6 + 6 + 18);
  EXPECT_EQ(attr[0].rows(), s.V.rows());
  // The midpoint of edge 0-3 carries the averaged attribute.
  for (int i = 0; i < s.V.rows(); ++i) {
    if ((s.V.row(i) - Eigen::RowVector3d(0, 0.5, 0.5)).norm() < 1e-12) {
      EXPECT_DOUBLE_EQ(attr[0](i, 0), 2.0);
    }
  }
}
}  // namespace
}  // namespace facerig::recon

namespace facerig::recon {
namespace {
TEST(Subdivide, LoopConvergesTowardsTheSphere) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  Sphere(50, 12, 6, &V, &F);  // coarse: faceted
  Mesh m{V, F, {}, {}};
  Mesh mid = SubdivideMidpoint(m, 3), loop = SubdivideLoop(m, 3);
  EXPECT_EQ(mid.V.rows(), loop.V.rows());
  // Crease sharpness: the largest angle between a face's normal and its corners' vertex normals.
  auto crease = [](const Mesh& x) {
    Eigen::MatrixXd FN = FaceNormals(x.V, x.F), VN = VertexNormals(x.V, x.F);
    double worst = 0;
    for (int f = 0; f < x.F.rows(); ++f) {
      for (int k = 0; k < 3; ++k) worst = std::max(worst, std::acos(std::min(1.0, FN.row(f).dot(VN.row(x.F(f, k))))));
    }
    return worst;
  };
  // Midpoints keep the coarse facets' creases; Loop smooths them.
  EXPECT_LT(crease(loop), 0.5 * crease(mid));
}
}  // namespace
}  // namespace facerig::recon

namespace facerig::recon {
namespace {
// The Loop operator is SubdivideLoop as a matrix: same old-vertex positions, on an open mesh too
// (boundary rules), and rows that sum to 1 (affine).
TEST(Subdivide, LoopVertexOperatorMatchesSubdivideLoop) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  Sphere(50, 12, 6, &V, &F);
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 2);
  for (int i = 0; i < V.rows(); ++i) V.row(i) += Eigen::RowVector3d(g(rng), g(rng), g(rng));
  Eigen::MatrixXi open(F.rows() - 12, 3);  // the north cap removed: a boundary
  open = F.bottomRows(F.rows() - 12);
  for (const Eigen::MatrixXi* tris : {&F, &open}) {
    for (int levels : {1, 2, 3}) {
      Mesh sub = SubdivideLoop(Mesh{V, *tris, {}, {}}, levels);
      Eigen::SparseMatrix<double> P = LoopVertexOperator(*tris, static_cast<int>(V.rows()), levels);
      ASSERT_EQ(P.rows(), V.rows());
      Eigen::MatrixXd moved = P * V;
      EXPECT_LT((moved - sub.V.topRows(V.rows())).cwiseAbs().maxCoeff(), 1e-9) << levels;
      Eigen::VectorXd ones = P * Eigen::VectorXd::Ones(V.rows());
      EXPECT_LT((ones.array() - 1).abs().maxCoeff(), 1e-12);
      if (levels == 1) {  // one step: exactly the matrix of the step, rows of the old vertices
        Eigen::SparseMatrix<double> S = LoopStepMatrix(*tris, static_cast<int>(V.rows()));
        EXPECT_LT((Eigen::MatrixXd(S * V) - sub.V).cwiseAbs().maxCoeff(), 1e-9);
      }
    }
  }
}
}  // namespace
}  // namespace facerig::recon
