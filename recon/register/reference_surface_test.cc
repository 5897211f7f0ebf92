#include "recon/register/reference_surface.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "recon/geom/subdivide.h"
#include "recon/geom/topology.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() {
  static Template* t = [] {
    auto r = LoadTemplate();
    if (!r.ok()) throw std::runtime_error(r.error().ToString());
    return new Template(std::move(*r));
  }();
  return *t;
}

// The reference's Loop surface against the true base (the simulator's Loop surface of the subject's
// ICT control mesh), face region, mm: normal_rms = rms distance of the true TU positions from the
// reference surface; mean = mean 3D distance of each true TU position from the reference's own point
// for that vertex, where its control vertex's normal meets its surface (the simulator's convention,
// hw_sim/face/dense_mesh.h: the smoothing moves no anatomy along the skin).
struct RefError {
  double normal_rms = 0, mean = 0;
};
RefError Measure(const ReferenceSurface& r, const testing::SimScan& s) {
  const int n = Tmpl().num_vertices();
  const Mesh loop = SubdivideLoop(Mesh{r.control.V, Tmpl().mesh.F, {}, {}}, r.levels);
  const SurfaceIndex surface(loop.V, loop.F);
  const Eigen::MatrixXd N = VertexNormals(r.control.V, Tmpl().mesh.F);
  RefError e;
  int count = 0;
  for (int i = 0; i < n; ++i) {
    if (!Tmpl().InFace(i)) continue;
    const Eigen::Vector3d q = s.base_mm.row(i).transpose();
    const SurfacePoint c = surface.Closest(q, 5.0);
    SurfacePoint x = surface.RayBothWays(r.control.V.row(i).transpose(), N.row(i).transpose().normalized(), 3.0);
    // A normal that leaves past the skin's edge (lids, lips): the nearest point, as the simulator clamps.
    if (!x.found) x = surface.Closest(r.control.V.row(i).transpose(), 3.0);
    e.normal_rms += c.found ? c.distance * c.distance : 25.0;
    e.mean += x.found ? (x.point - q).norm() : 5.0;
    ++count;
  }
  e.normal_rms = std::sqrt(e.normal_rms / count);
  e.mean /= count;
  return e;
}

// A start several mm off the scan: the truth moved by a few mm and rotated. It tests the fit's
// convergence from a rough pose, not a registration (which leaves ~0.3 mm), so these fits turn the TU
// gate off (the end of this test runs the default on the true TU).
Mesh RoughTu(const testing::SimScan& s) {
  Mesh tu = Tmpl().mesh;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitY()).toRotationMatrix();
  tu.V = (s.base_mm * R.transpose()).rowwise() + Eigen::RowVector3d(2, -1, 1.5);
  return tu;
}

// In-span subjects (sim::RealismOptions::InSpan()), where the true base is exactly a Loop surface of an
// ICT combination, so the fit has an exact answer to converge to: a test of the fitting machinery.
// On out-of-model subjects the reference cannot follow the shape the model lacks (0.45 mm rms along
// the normal on seed 41, issue #12's note); the displacement map's figures there are dpmap_test's.
// Neutral and expression scans at test scale (2 Loop levels, as the reference): the fitted (robust)
// surface lies within a few microns of the truth along the normal, closer than a least-squares fit, against ~0.3 mm for registered TU meshes
// and 0.014 mm of detail sd (what the displacement map needs).
TEST(ReferenceSurface, FitsTheTrueBaseNeutralAndExpression) {
  auto neutral = testing::MakeSimScan(41, "neutral", 2, 0, sim::RealismOptions::InSpan());
  SurfaceIndex ni(neutral.scan.V, neutral.scan.F);
  // The modes alone (no normal field): the in-span neutral has one exact answer. With the field
  // (the default) the field and the modes share the shape along the normal, so the surface is as
  // close but its points may slide along it: measured 0.053 mm mean at this stop, against ~0.3 mm
  // of a registered TU mesh's tangential error; the map measures heights at foot points
  // (dpmap/displacement.h) and does not use that placement.
  ReferenceOptions rough;  // from RoughTu: no TU gate (above)
  rough.tu_gate_mm = 0;
  ReferenceOptions modes_alone = rough;
  modes_alone.field_rms_mm = 0;
  auto rn = FitReferenceSurface(Tmpl(), ni, RoughTu(neutral), nullptr, nullptr, modes_alone);
  ASSERT_TRUE(rn.ok()) << rn.error().ToString();
  RefError en = Measure(*rn, neutral);
  std::printf("neutral: normal rms %.4f mm, mean %.4f mm, fit rms %.4f mm\n", en.normal_rms,
              en.mean, rn->rms_mm);
  EXPECT_LT(en.normal_rms, 0.01);
  EXPECT_LT(en.mean, 0.03);
  EXPECT_EQ(rn->identity.size(), 100);
  EXPECT_EQ(rn->expression.size(), 0);
  auto rf = FitReferenceSurface(Tmpl(), ni, RoughTu(neutral), nullptr, nullptr, rough);
  ASSERT_TRUE(rf.ok()) << rf.error().ToString();
  RefError ef = Measure(*rf, neutral);
  std::printf("neutral with the normal field: normal rms %.4f mm, mean %.4f mm, fit rms %.4f mm\n", ef.normal_rms,
              ef.mean, rf->rms_mm);
  EXPECT_LT(ef.normal_rms, 0.01);
  EXPECT_EQ(rf->identity.size(), 100);
  for (const char* expr : {"smile", "brow_raiser"}) {
    auto s = testing::MakeSimScan(41, expr, 2, 0, sim::RealismOptions::InSpan());
    SurfaceIndex si(s.scan.V, s.scan.F);
    const auto* def = sim::FindExpression(testing::World().expressions, expr);
    auto re = FitReferenceSurface(Tmpl(), si, RoughTu(s), &def->weights, &*rn, rough);
    ASSERT_TRUE(re.ok()) << re.error().ToString();
    RefError e = Measure(*re, s);
    std::printf("%s: normal rms %.4f mm, mean %.4f mm, fit rms %.4f mm\n", expr, e.normal_rms,
                e.mean, re->rms_mm);
    EXPECT_LT(e.normal_rms, 0.008) << expr;
    EXPECT_LT(e.mean, 0.03) << expr;
    // Least squares bends the broad modes into the grooves; the robust default follows the skin.
    ReferenceOptions ls = rough;
    ls.fit.robust_scale_mm = 0;
    auto rl = FitReferenceSurface(Tmpl(), si, RoughTu(s), &def->weights, &*rn, ls);
    ASSERT_TRUE(rl.ok());
    RefError el = Measure(*rl, s);
    std::printf("%s least squares: normal rms %.4f mm, mean %.4f mm\n", expr, el.normal_rms, el.mean);
    EXPECT_LT(e.normal_rms, el.normal_rms) << expr;
    EXPECT_EQ(re->expression.size(), static_cast<int>(Tmpl().model->expression_names.size()));
  }
  // The defaults (TU gate on) with the TU mesh on the scan (the true base, an exact registration): the
  // gate never binds on skin the TU covers, so the same bars hold.
  auto rg = FitReferenceSurface(Tmpl(), ni, Mesh{neutral.base_mm, Tmpl().mesh.F, {}, {}}, nullptr, nullptr, {});
  ASSERT_TRUE(rg.ok()) << rg.error().ToString();
  RefError eg = Measure(*rg, neutral);
  std::printf("neutral, gated on the true TU: normal rms %.4f mm, mean %.4f mm\n", eg.normal_rms, eg.mean);
  EXPECT_LT(eg.normal_rms, 0.01);
}

// The TU gate (header): multi-view stereo closes what no camera sees with a surface of its own (a
// Poisson cap over a nostril, joined smoothly to the skin around it), which registration leaves: the
// TU's vertices stay behind it. Here: the in-span neutral's scan with a smooth bump on the cheek, 8 mm
// high and 12 mm in radius (the scan's own surface, continuous with the skin), and the true base as the
// TU mesh. Without the gate the follow stage creeps up the bump (max_distance_mm, 3, per round); with
// it a sample takes scan points only within tu_gate_mm of the TU's own sample, so the surface leaves
// the TU by about the gate at most: the bar is tu_gate_mm plus 0.5 mm for the smoothing's overshoot.
TEST(ReferenceSurface, GateKeepsTheReferenceOffACap) {
  auto s = testing::MakeSimScan(41, "neutral", 2, 0, sim::RealismOptions::InSpan());
  // The cheek point: the base vertex nearest the middle of the outer eye corner and the mouth corner.
  const Eigen::RowVector3d mid = 0.5 * (s.base_mm.row(Tmpl().landmarks[36]) + s.base_mm.row(Tmpl().landmarks[48]));
  int c = 0;
  (s.base_mm.rowwise() - mid).rowwise().squaredNorm().minCoeff(&c);
  const Eigen::RowVector3d p0 = s.base_mm.row(c);
  const Eigen::MatrixXd SN = VertexNormals(s.scan.V, s.scan.F);
  const double radius_mm = 12, height_mm = 8;
  Eigen::MatrixXd V2 = s.scan.V;
  for (int i = 0; i < V2.rows(); ++i) {
    const double q = (V2.row(i) - p0).norm() / radius_mm;
    if (q < 1) V2.row(i) += height_mm * (1 - q * q) * (1 - q * q) * SN.row(i).normalized();
  }
  const Eigen::MatrixXi& F2 = s.scan.F;
  SurfaceIndex index(V2, F2);
  const Mesh tu{s.base_mm, Tmpl().mesh.F, {}, {}};
  auto departure_near = [&](const ReferenceSurface& r, double radius, double* face_mean) {
    double m = 0, fm = 0;
    int fc = 0;
    for (int v = 0; v < Tmpl().num_vertices(); ++v) {
      if (!Tmpl().InFace(v)) continue;
      if ((s.base_mm.row(v) - p0).norm() < radius) m = std::max(m, std::abs(r.departure_mm[v]));
      fm += std::abs(r.departure_mm[v]);
      ++fc;
    }
    *face_mean = fm / fc;
    return m;
  };
  ReferenceOptions off;
  off.tu_gate_mm = 0;
  auto r0 = FitReferenceSurface(Tmpl(), index, tu, nullptr, nullptr, off);
  ASSERT_TRUE(r0.ok()) << r0.error().ToString();
  auto r1 = FitReferenceSurface(Tmpl(), index, tu, nullptr, nullptr, {});
  ASSERT_TRUE(r1.ok()) << r1.error().ToString();
  double fm0 = 0, fm1 = 0;
  const double d0 = departure_near(*r0, radius_mm, &fm0), d1 = departure_near(*r1, radius_mm, &fm1);
  std::printf(
      "an 8 mm bump the TU leaves: the reference's departure under it %.3f mm without the gate, %.3f with "
      "(face mean |departure| %.3f / %.3f mm)\n",
      d0, d1, fm0, fm1);
  EXPECT_GT(d0, ReferenceOptions{}.tu_gate_mm + 1);  // the scenario does what it says: ungated, it climbs
  EXPECT_LT(d1, ReferenceOptions{}.tu_gate_mm + 0.5);
}

TEST(ReferenceSurface, BadInputs) {
  auto s = testing::MakeSimScan(42, "neutral", 0);
  SurfaceIndex si(s.scan.V, s.scan.F);
  Mesh small{s.base_mm.topRows(10), Tmpl().mesh.F.topRows(2), {}, {}};
  auto r = FitReferenceSurface(Tmpl(), si, small, nullptr, nullptr, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("topology"), std::string::npos);
  std::map<std::string, double> bad{{"noSuchShape", 1.0}};
  auto u = FitReferenceSurface(Tmpl(), si, RoughTu(s), &bad, nullptr, {});
  ASSERT_FALSE(u.ok());
  EXPECT_NE(u.error().message.find("noSuchShape"), std::string::npos);
  ReferenceSurface short_neutral;
  short_neutral.identity = Eigen::VectorXd::Zero(5);
  std::map<std::string, double> smile{{"mouthSmile_L", 0.5}};
  auto m = FitReferenceSurface(Tmpl(), si, RoughTu(s), &smile, &short_neutral, {});
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.error().message.find("identity coefficients"), std::string::npos);
  ReferenceOptions o;
  o.levels = 7;
  EXPECT_FALSE(FitReferenceSurface(Tmpl(), si, RoughTu(s), nullptr, nullptr, o).ok());
}

}  // namespace
}  // namespace facerig::recon
