#include "recon/register/reference_surface.h"

#include <gtest/gtest.h>

#include <cmath>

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

// A TU mesh as registration leaves it, for the start pose: the truth moved by a few mm and rotated.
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
  ReferenceOptions modes_alone;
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
  auto rf = FitReferenceSurface(Tmpl(), ni, RoughTu(neutral), nullptr, nullptr, {});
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
    auto re = FitReferenceSurface(Tmpl(), si, RoughTu(s), &def->weights, &*rn, {});
    ASSERT_TRUE(re.ok()) << re.error().ToString();
    RefError e = Measure(*re, s);
    std::printf("%s: normal rms %.4f mm, mean %.4f mm, fit rms %.4f mm\n", expr, e.normal_rms,
                e.mean, re->rms_mm);
    EXPECT_LT(e.normal_rms, 0.008) << expr;
    EXPECT_LT(e.mean, 0.03) << expr;
    // Least squares bends the broad modes into the grooves; the robust default follows the skin.
    ReferenceOptions ls;
    ls.fit.robust_scale_mm = 0;
    auto rl = FitReferenceSurface(Tmpl(), si, RoughTu(s), &def->weights, &*rn, ls);
    ASSERT_TRUE(rl.ok());
    RefError el = Measure(*rl, s);
    std::printf("%s least squares: normal rms %.4f mm, mean %.4f mm\n", expr, el.normal_rms, el.mean);
    EXPECT_LT(e.normal_rms, el.normal_rms) << expr;
    EXPECT_EQ(re->expression.size(), static_cast<int>(Tmpl().model->expression_names.size()));
  }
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
