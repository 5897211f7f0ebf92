#include "recon/register/nicp.h"

#include <gtest/gtest.h>

#include <cmath>

#include "recon/geom/subdivide.h"
#include "recon/geom/topology.h"
#include "recon/template/template.h"
#include "recon/testing/skin_template.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() { return testing::SkinTemplate(); }

// The scan: the template's own surface, sampled finer (so that closest points are not its vertices).
struct Scan {
  Mesh mesh = SubdivideMidpoint(Mesh{Tmpl().mesh.V, Tmpl().mesh.F, {}, {}}, 1);
  SurfaceIndex index{mesh.V, mesh.F};
};
const Scan& TheScan() {
  static Scan* s = new Scan;
  return *s;
}

double MedianFaceResidual(const NicpResult& r) {
  std::vector<double> res;
  for (int i = 0; i < r.residual_mm.size(); ++i) {
    if (Tmpl().InFace(i) && r.residual_mm[i] >= 0) res.push_back(r.residual_mm[i]);
  }
  std::nth_element(res.begin(), res.begin() + res.size() / 2, res.end());
  return res[res.size() / 2];
}

// Mean over the face vertices of |A_i - B_i| (mm).
double MeanFaceDistance(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) {
  double sum = 0;
  int n = 0;
  for (int i = 0; i < A.rows(); ++i) {
    if (!Tmpl().InFace(i)) continue;
    sum += (A.row(i) - B.row(i)).norm();
    ++n;
  }
  return sum / n;
}

Result<NicpResult> RunNicp(const Eigen::MatrixXd& start, double anchor, const std::vector<int>& lm_vertices = {},
                           const Eigen::MatrixXd& lm_targets = Eigen::MatrixXd(0, 3)) {
  NicpInput in;
  in.V = &start;
  in.F = &Tmpl().mesh.F;
  in.scan = &TheScan().index;
  in.landmark_vertices = lm_vertices;
  in.landmark_targets = lm_targets;
  NicpOptions o;
  o.tangent_anchor = anchor;
  // The anchor is Amberg's energy's term (registration leaves it off by default). Over the displacement
  // level the membrane itself resists sliding relative to the graph levels' fit, and the anchor adds less.
  o.vertex_level = VertexLevel::kAffine;
  return NonRigidIcp(in, o);
}

// A start 1 mm off the scan along its normals, where the truth is the start moved straight back: both
// reach the scan; without the anchor the skin also slides along it on the way.
TEST(Nicp, TangentAnchorLetsTheSurfaceOntoTheScan) {
  const Eigen::MatrixXd& V = Tmpl().mesh.V;
  const Eigen::MatrixXd start = V + VertexNormals(V, Tmpl().mesh.F);
  double off[2];
  for (double anchor : {0.0, 0.3}) {
    auto r = RunNicp(start, anchor);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    const double mean = MeanFaceDistance(r->V, V);
    std::printf("anchor %.1f: median residual %.4f mm, mean distance to the true positions %.3f mm\n", anchor,
                MedianFaceResidual(*r), mean);
    EXPECT_LT(MedianFaceResidual(*r), 0.05) << anchor;
    off[anchor > 0] = mean;
  }
  EXPECT_LT(off[1], 0.25);
  EXPECT_LT(off[1], 0.6 * off[0]);
}

// A start already on the scan and a landmark 4 mm along the skin from its vertex (the chin tip): NICP
// drags the skin around it along the surface; the anchor holds it, and both stay on the scan.
TEST(Nicp, TangentAnchorResistsSliding) {
  const Eigen::MatrixXd& V = Tmpl().mesh.V;
  const int chin = Tmpl().landmarks[8];
  // The vertex nearest to 4 mm from the chin tip, upwards along the profile.
  int target = -1;
  double best = 1e9;
  for (int i = 0; i < V.rows(); ++i) {
    const Eigen::RowVector3d d = V.row(i) - V.row(chin);
    if (d.y() <= 0) continue;
    const double e = std::abs(d.norm() - 4);
    if (e < best) {
      best = e;
      target = i;
    }
  }
  ASSERT_GE(target, 0);
  Eigen::MatrixXd lm = V.row(target);
  double moved[2];
  for (int k = 0; k < 2; ++k) {
    auto r = RunNicp(V, k == 0 ? 0.0 : 0.3, {chin}, lm);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    // Mean motion of the skin 5..20 mm from the chin tip (not the landmark's own vertex).
    double sum = 0;
    int n = 0;
    for (int i = 0; i < V.rows(); ++i) {
      const double d = (V.row(i) - V.row(chin)).norm();
      if (d < 5 || d > 20) continue;
      sum += (r->V.row(i) - V.row(i)).norm();
      ++n;
    }
    moved[k] = sum / n;
    EXPECT_LT(MedianFaceResidual(*r), 0.05) << k;
  }
  std::printf("skin around the chin dragged %.3f mm without the anchor, %.3f mm with 0.3\n", moved[0], moved[1]);
  EXPECT_GT(moved[0], 0.2);             // the landmark does drag the skin ...
  EXPECT_LT(moved[1], 0.3 * moved[0]);  // ... and the anchor holds it
}

TEST(Nicp, NegativeAnchorIsAnError) {
  NicpOptions o;
  o.tangent_anchor = -0.1;
  EXPECT_FALSE(o.Check().ok());
  o = NicpOptions();
  o.refactor_iterations = -1;
  EXPECT_FALSE(o.Check().ok());
  o = NicpOptions();
  o.solve_tolerance = 0;
  EXPECT_FALSE(o.Check().ok());
  o = NicpOptions();
  o.displacement_stiffness = 0;
  EXPECT_FALSE(o.Check().ok());
  o.vertex_level = VertexLevel::kAffine;  // not used by affine levels
  EXPECT_TRUE(o.Check().ok());
}

// The level's factor reused by conjugate gradients gives the registration a factorisation per step
// gives: the same steps, and vertices within a small fraction of converge_mm (the motion NICP itself
// stops at) of each other, with one factorisation per stiffness level.
TEST(Nicp, ReusedFactorMatchesAFactorisationPerStep) {
  const Eigen::MatrixXd& V = Tmpl().mesh.V;
  // A start off the scan by a smooth field (1.5 mm along the normals, varying over the face) and a
  // landmark pulling the chin: correspondences are accepted and dropped between steps.
  const Eigen::MatrixXd N = VertexNormals(V, Tmpl().mesh.F);
  Eigen::MatrixXd start = V;
  for (int i = 0; i < V.rows(); ++i) start.row(i) += 1.5 * std::sin(V(i, 0) / 20.0) * N.row(i);
  const int chin = Tmpl().landmarks[8];
  Eigen::MatrixXd lm = V.row(chin) + Eigen::RowVector3d(0, 2, 0);
  NicpInput in;
  in.V = &start;
  in.F = &Tmpl().mesh.F;
  in.scan = &TheScan().index;
  in.landmark_vertices = {chin};
  in.landmark_targets = lm;
  NicpOptions every;  // affine maps per vertex at every level: the reuse on the largest system
  every.graph_levels = 0;
  every.vertex_level = VertexLevel::kAffine;
  every.refactor_iterations = 0;
  NicpOptions reuse = every;
  reuse.refactor_iterations = NicpOptions().refactor_iterations;
  auto a = NonRigidIcp(in, every);
  auto b = NonRigidIcp(in, reuse);
  ASSERT_TRUE(a.ok()) << a.error().ToString();
  ASSERT_TRUE(b.ok()) << b.error().ToString();
  EXPECT_EQ(a->factorizations, a->steps);
  EXPECT_EQ(a->cg_iterations, 0);
  EXPECT_EQ(b->steps, a->steps);
  EXPECT_EQ(b->factorizations, static_cast<int>(reuse.stiffness.size()));  // every CG solve converged
  EXPECT_GT(b->cg_iterations, 0);
  const double diff = (a->V - b->V).rowwise().norm().maxCoeff();
  std::printf("%d steps: %d factorisations + %d CG iterations; largest vertex difference %.2g mm\n", b->steps,
              b->factorizations, b->cg_iterations, diff);
  EXPECT_LT(diff, 0.05 * reuse.converge_mm);
}

// The stiff levels on the deformation graph fit as Amberg's per-vertex levels do, and the default's last
// level (displacements over the graph's fit) as the per-vertex affine maps do after the same graph
// levels: each pair ends on the scan, with mean distances to the true positions within converge_mm.
TEST(Nicp, CoarseLevelsOnTheGraphFitAsPerVertexLevelsDo) {
  const Eigen::MatrixXd& V = Tmpl().mesh.V;
  const Eigen::MatrixXd N = VertexNormals(V, Tmpl().mesh.F);
  Eigen::MatrixXd start = V;
  for (int i = 0; i < V.rows(); ++i) start.row(i) += 1.5 * std::sin(V(i, 0) / 20.0) * N.row(i);
  NicpInput in;
  in.V = &start;
  in.F = &Tmpl().mesh.F;
  in.scan = &TheScan().index;
  double err[3];
  const char* names[3] = {"affine per vertex (Amberg)", "graph levels + affine", "graph levels + displacement"};
  for (int k = 0; k < 3; ++k) {
    NicpOptions o;
    // The formulations compared on Amberg's energy (quadratic data term): the robust weights' path is
    // not convex, and each formulation may leave it at a slightly different point.
    o.robust_scale_mm = o.robust_scale_final_mm = 0;
    if (k == 0) o.graph_levels = 0;
    if (k < 2) o.vertex_level = VertexLevel::kAffine;
    auto r = NonRigidIcp(in, o);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    EXPECT_LT(MedianFaceResidual(*r), 0.05) << k;
    err[k] = MeanFaceDistance(r->V, V);
    if (k > 0) {
      EXPECT_GT(r->graph_nodes, 500);
      EXPECT_LT(r->graph_nodes, static_cast<int>(V.rows()) / 4);
    }
    std::printf("%s: %d steps, mean distance to the true positions %.4f mm\n", names[k], r->steps, err[k]);
  }
  EXPECT_LT(std::abs(err[1] - err[0]), NicpOptions().converge_mm);
  EXPECT_LT(std::abs(err[2] - err[1]), NicpOptions().converge_mm);
}

// A scan whose surface is wrong in one place, as multi-view stereo's can be (a hole's fill bulging out, a
// far wall met across a nostril): a cheek disk of radius 12 mm moved 4 mm outwards along the normal. With
// hard rejection only (8 mm) the skin follows it; with the robust weights (the default) the disk's far
// points pull little once the rest of the face is close, and the skin there stays with its neighbours.
TEST(Nicp, RobustWeightsDoNotFollowAWrongPatch) {
  const Eigen::MatrixXd& V = Tmpl().mesh.V;
  const Eigen::MatrixXd N = VertexNormals(V, Tmpl().mesh.F);
  const Eigen::RowVector3d centre = V.row(Tmpl().landmarks[3]);  // jaw contour, on the cheek's side
  Mesh bad = TheScan().mesh;
  const Eigen::MatrixXd bad_N = VertexNormals(bad.V, bad.F);
  for (int i = 0; i < bad.V.rows(); ++i) {
    if ((bad.V.row(i) - centre).norm() < 12) bad.V.row(i) += 4 * bad_N.row(i);
  }
  SurfaceIndex bad_index(bad.V, bad.F);
  Eigen::MatrixXd start = V;
  for (int i = 0; i < V.rows(); ++i) start.row(i) += 1.5 * std::sin(V(i, 0) / 20.0) * N.row(i);
  NicpInput in;
  in.V = &start;
  in.F = &Tmpl().mesh.F;
  in.scan = &bad_index;
  std::vector<int> disk;
  for (int i = 0; i < V.rows(); ++i) {
    if ((V.row(i) - centre).norm() < 8) disk.push_back(i);
  }
  ASSERT_GT(disk.size(), 5u);
  double disk_err[2], face_err[2];
  for (int k = 0; k < 2; ++k) {
    NicpOptions o;
    if (k == 0) o.robust_scale_mm = o.robust_scale_final_mm = 0;
    auto r = NonRigidIcp(in, o);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    double e = 0;
    for (int i : disk) e += (r->V.row(i) - V.row(i)).norm();
    disk_err[k] = e / double(disk.size());
    face_err[k] = MeanFaceDistance(r->V, V);
    std::printf("%s: inner disk (%zu vertices) %.3f mm from the true skin, face mean %.3f mm\n",
                k ? "robust weights" : "hard rejection only", disk.size(), disk_err[k], face_err[k]);
  }
  // Hard rejection follows the patch (the inner disk ends more than half of its 4 mm out: the membrane
  // spreads the rest); the robust fit stays within a quarter of it, and the face as a whole is as good
  // (within converge_mm).
  EXPECT_GT(disk_err[0], 2.0);
  EXPECT_LT(disk_err[1], 1.0);
  EXPECT_LT(face_err[1], face_err[0] + NicpOptions().converge_mm);
}

}  // namespace
}  // namespace facerig::recon
