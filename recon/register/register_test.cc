#include "recon/register/register.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <random>

#include "recon/eval/truth_error.h"
#include "recon/scan/degrade.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

// These tests exercise the registration machinery (model fit, NICP, expression bases, robustness to
// bad input) on hw_sim's in-span subjects (sim::RealismOptions::InSpan(): identities of the template's
// own model, exact additive expressions, template frame), where an exact answer exists. They are not
// the product's accuracy on real faces: out_of_model_test.cc registers subjects the model cannot
// express, and issue #12's bars there are not met yet (README "Accuracy").
testing::SimScan InSpanScan(uint64_t seed, const std::string& expression, int levels) {
  return testing::MakeSimScan(seed, expression, levels, 0, sim::RealismOptions::InSpan());
}

const Template& Tmpl() {
  static Template* t = [] {
    auto r = LoadTemplate();
    if (!r.ok()) throw std::runtime_error(r.error().ToString());
    return new Template(std::move(*r));
  }();
  return *t;
}

// Options for the oracle's landmarks: exact points on the scan, as an annotator places them.
RegisterOptions Annotated() {
  RegisterOptions o;
  o.landmark_source = LandmarkSource::kAnnotated;
  return o;
}

struct Errors {
  double face_mean = 0, face_p95 = 0, landmark_max = 0;
};

Errors Measure(const Eigen::MatrixXd& tu, const testing::SimScan& s) {
  auto e = CompareToTruth(Tmpl(), tu, s.base_mm);
  EXPECT_TRUE(e.ok()) << e.error().ToString();
  if (!e.ok()) return {1e9, 1e9, 1e9};
  return {e->face_mean_mm, e->face_p95_mm, e->landmark_max_mm()};
}

Registration RegisterSim(const testing::SimScan& /*truth*/, const Mesh& scan, const Eigen::MatrixXd& landmarks,
                 const RegisterOptions& o = {}) {
  SurfaceIndex index(scan.V, scan.F);
  auto r = RegisterScan(Tmpl(), index, landmarks, o);
  EXPECT_TRUE(r.ok()) << r.error().ToString();
  return r.ok() ? std::move(*r) : Registration{};
}

void Report(const char* what, const Registration& r, const testing::SimScan& s, const Errors& e) {
  Errors m = Measure(r.model.coefficients.size() ? r.model.V : r.tu.V, s);
  std::printf("%s: model stage face mean %.3f mm; TU face mean %.3f p95 %.3f, landmark max %.3f mm\n", what,
              m.face_mean, e.face_mean, e.face_p95, e.landmark_max);
}

// Neutral scans of three subjects, exact landmarks (the oracle, to separate registration from detection).
TEST(Register, NeutralScansMatchTruth) {
  for (uint64_t seed : {11, 12, 13}) {
    auto s = InSpanScan(seed, "neutral", 2);
    Registration r = RegisterSim(s, s.scan, s.landmarks_mm, Annotated());
    Errors e = Measure(r.tu.V, s);
    Report(("seed " + std::to_string(seed)).c_str(), r, s, e);
    EXPECT_LE(e.face_mean, 0.5) << seed;
    EXPECT_LE(e.landmark_max, 2.0) << seed;
    // The TU mesh keeps the template's topology and UVs.
    EXPECT_EQ(r.tu.F, Tmpl().mesh.F);
    EXPECT_TRUE(r.tu.has_uv());
  }
}

// Subjects outside the model's span: the shape model is cut to 20 of the 100 modes the subject was made
// from, so the non-rigid ICP has to close the rest. Per-vertex truth is strict here: NICP fixes the
// surface but cannot see tangential sliding on smooth skin, so the bar is the measured 0.86 mm plus
// margin, and at least a 40% cut of the model stage's error (see the issue note).
TEST(Register, NicpClosesWhatTheModelCannotExpress) {
  auto s = InSpanScan(14, "neutral", 2);
  RegisterOptions o;
  o.model.modes = 20;
  // The modes alone: with the normal field beside them (RegisterOptions::model_field_rms_mm, the
  // default) the model stage is 1.09 mm and the TU mesh 0.80 (0.745 without it): with 20 modes the field
  // takes shape the missing modes would have placed along the skin.
  o.model_field_rms_mm = 0;
  Registration r = RegisterSim(s, s.scan, s.landmarks_mm, o);
  Errors model = Measure(r.model.V, s), e = Measure(r.tu.V, s);
  Report("20-mode model", r, s, e);
  EXPECT_GT(model.face_mean, 1.2);  // the truncated model alone is far off ...
  EXPECT_LE(e.face_mean, 0.95);     // ... NICP halves that
  EXPECT_LT(e.face_mean, 0.6 * model.face_mean);
  EXPECT_LE(e.landmark_max, 2.0);
  // The surface itself is matched: median residual to the scan well under the scan's detail depth.
  std::vector<double> res;
  for (int i = 0; i < r.nicp.residual_mm.size(); ++i) {
    if (Tmpl().InFace(i) && r.nicp.residual_mm[i] >= 0) res.push_back(r.nicp.residual_mm[i]);
  }
  std::nth_element(res.begin(), res.begin() + res.size() / 2, res.end());
  EXPECT_LT(res[res.size() / 2], 0.1);
}

// Real-scan defects: noise, outliers, chin and ear holes, cropped neck; landmarks with detector-like
// noise (1 mm) and one landmark 25 mm off.
TEST(Register, DegradedScanAndNoisyLandmarks) {
  auto s = InSpanScan(15, "neutral", 2);
  DegradeOptions d = TypicalDefects(s.landmarks_mm, 15);
  Mesh scan = Degrade(s.scan, d);
  Eigen::MatrixXd lm = s.landmarks_mm;
  std::mt19937 rng(15);
  std::normal_distribution<double> noise(0, 1.0 / std::sqrt(3.0));
  for (int l = 0; l < lm.rows(); ++l) {
    for (int k = 0; k < 3; ++k) lm(l, k) += noise(rng);
  }
  lm.row(48) += Eigen::RowVector3d(25, 0, 0);
  lm.row(5).setConstant(std::nan(""));  // missing
  RegisterOptions o;
  o.model.modes = 50;
  Registration r = RegisterSim(s, scan, lm, o);
  Errors e = Measure(r.tu.V, s);
  Report("degraded", r, s, e);
  EXPECT_FALSE(r.landmark_used[48]);  // the 25 mm outlier was dropped by the robust fit
  EXPECT_LE(e.face_mean, 0.6);        // stated tolerance for degraded input: +0.1 mm
  EXPECT_LE(e.landmark_max, 2.5);     // and +0.5 mm on landmarks
}

// Per-landmark confidence (RegisterScan's landmark_confidence): ten annotated landmarks placed 4 mm
// along the skin from their true points (eye and mouth corners, nose wings, lips). At confidence 1 the
// held landmark term keeps their vertices on the wrong points, over the 2 mm bar exact landmarks meet
// (NeutralScansMatchTruth); given the low confidence a triangulation gives points its views disagree
// on, the surface decides and every one of them comes back within it.
TEST(Register, LowConfidenceLandmarksDoNotHoldTheirVertices) {
  auto s = InSpanScan(16, "neutral", 2);
  const std::vector<int> wrong = {36, 39, 42, 45, 31, 35, 48, 54, 51, 57};
  Eigen::MatrixXd lm = s.landmarks_mm;
  Eigen::VectorXd confidence = Eigen::VectorXd::Ones(lm.rows());
  for (int l : wrong) {
    lm.row(l) += Eigen::RowVector3d(4, 0, 0);  // along the skin (x is across the face)
    confidence[l] = 0.02;
  }
  SurfaceIndex index(s.scan.V, s.scan.F);
  auto trusted = RegisterScan(Tmpl(), index, lm, Annotated());
  auto weighed = RegisterScan(Tmpl(), index, lm, confidence, Annotated());
  ASSERT_TRUE(trusted.ok() && weighed.ok());
  auto a = CompareToTruth(Tmpl(), trusted->tu.V, s.base_mm), b = CompareToTruth(Tmpl(), weighed->tu.V, s.base_mm);
  ASSERT_TRUE(a.ok() && b.ok());
  double a_min = 1e9, b_max = 0;
  for (int l : wrong) {
    a_min = std::min(a_min, a->landmark_mm[l]);
    b_max = std::max(b_max, b->landmark_mm[l]);
  }
  std::printf(
      "10 landmarks 4 mm off: at confidence 1 their vertices are %.2f mm or more from the truth, at 0.02 "
      "at most %.2f mm; face mean %.3f -> %.3f mm\n",
      a_min, b_max, a->face_mean_mm, b->face_mean_mm);
  EXPECT_GT(a_min, 2.0);  // held on the wrong points: every one of them over the bar ...
  EXPECT_LE(b_max, 2.0);  // ... and every one within it
  EXPECT_LT(b->face_mean_mm, a->face_mean_mm);
  EXPECT_EQ(weighed->landmark_confidence[36], 0.02);
  // Out of range is refused.
  confidence[0] = 1.5;
  EXPECT_EQ(RegisterScan(Tmpl(), index, lm, confidence, Annotated()).error().code, ErrorCode::kInvalidArgument);
}

// A detector's miss (RegisterOptions::detected_landmark_scale_mm): one detected mouth corner 6 mm off
// along the skin, the others exact. The shape model, fitted to the whole surface, puts that vertex
// several mm from the point, so NICP lets it guide little; with the check off NICP drags the corner
// towards the miss (detected landmarks fade, but start at full weight).
TEST(Register, ADetectedLandmarkTheModelDisagreesWithGuidesLittle) {
  auto s = InSpanScan(15, "neutral", 2);
  Eigen::MatrixXd lm = s.landmarks_mm;
  lm.row(54) += Eigen::RowVector3d(6, 0, 0);  // along the skin (x is across the face)
  RegisterOptions off;
  off.detected_landmark_scale_mm = 0;
  Registration checked = RegisterSim(s, s.scan, lm), dragged = RegisterSim(s, s.scan, lm, off);
  auto a = CompareToTruth(Tmpl(), checked.tu.V, s.base_mm), b = CompareToTruth(Tmpl(), dragged.tu.V, s.base_mm);
  ASSERT_TRUE(a.ok() && b.ok());
  std::printf(
      "mouth corner 6 mm off: its vertex %.2f mm from the truth (model %.2f mm away, weight %.3f); without "
      "the check %.2f mm\n",
      a->landmark_mm[54], checked.landmark_model_mm[54], checked.landmark_model_weight[54], b->landmark_mm[54]);
  EXPECT_GT(checked.landmark_model_mm[54], 2 * 2.0);      // the model disagrees by more than twice the scale ...
  EXPECT_LT(checked.landmark_model_weight[54], 0.15);     // ... so the point guides NICP little ...
  EXPECT_LE(a->landmark_mm[54], 1.0);                     // ... and the corner stays near its truth,
  EXPECT_GT(b->landmark_mm[54], 2 * a->landmark_mm[54]);  // where without the check it is dragged
  EXPECT_EQ(dragged.landmark_model_weight[54], 1.0);
  int doubted = 0;
  for (int l = 0; l < 68; ++l) doubted += l != 54 && checked.landmark_model_weight[l] < 0.5;
  EXPECT_EQ(doubted, 0);  // the exact ones keep their weight
}

// All 19 expressions of one subject: neutral registration, deformation transfer of the template's
// expression onto the subject's TU mesh as the start, then the expression model and NICP.
TEST(Register, AllExpressionsOfASubject) {
  auto neutral = InSpanScan(17, "neutral", 1);
  Registration rn = RegisterSim(neutral, neutral.scan, neutral.landmarks_mm, Annotated());
  double worst_mean = 0, worst_lm = 0;
  for (const auto& def : testing::World().expressions) {
    if (def.name == "neutral") continue;
    auto s = InSpanScan(17, def.name, 1);
    auto start = MakeExpressionStart(Tmpl(), rn.tu.V, def.weights);
    ASSERT_TRUE(start.ok()) << start.error().ToString();
    SurfaceIndex index(s.scan.V, s.scan.F);
    auto r = RegisterScan(Tmpl(), index, s.landmarks_mm, Annotated(), &*start);
    ASSERT_TRUE(r.ok()) << def.name << ": " << r.error().ToString();
    Errors st = Measure(start->shape, s), e = Measure(r->tu.V, s);
    std::printf("%-14s start %.3f mm -> TU face mean %.3f p95 %.3f landmark max %.3f (%s basis)\n", def.name.c_str(),
                st.face_mean, e.face_mean, e.face_p95, e.landmark_max, r->expression_basis.c_str());
    EXPECT_LE(e.face_mean, 0.5) << def.name;
    EXPECT_LE(e.landmark_max, 2.0) << def.name;
    worst_mean = std::max(worst_mean, e.face_mean);
    worst_lm = std::max(worst_lm, e.landmark_max);
  }
  std::printf("worst over 19 expressions: face mean %.3f mm, landmark %.3f mm\n", worst_mean, worst_lm);
}

// An expression with detector-like landmarks: 1 mm noise, the jaw contour missing and three points
// 25-30 mm off (as a 2D detector gives on an unfamiliar expression): the wild ones are dropped and the
// TU mesh stays within the bars.
TEST(Register, ExpressionWithWrongLandmarks) {
  auto neutral = InSpanScan(18, "neutral", 1);
  Registration rn = RegisterSim(neutral, neutral.scan, neutral.landmarks_mm);
  auto s = InSpanScan(18, "cheek_blowing", 1);
  Eigen::MatrixXd lm = s.landmarks_mm;
  std::mt19937 rng(18);
  std::normal_distribution<double> noise(0, 1.0 / std::sqrt(3.0));
  for (int l = 0; l < lm.rows(); ++l) {
    for (int k = 0; k < 3; ++k) lm(l, k) += noise(rng);
  }
  for (int l = 0; l < 17; ++l) lm.row(l).setConstant(std::nan(""));
  lm.row(66) += Eigen::RowVector3d(0, -30, 5);
  lm.row(67) += Eigen::RowVector3d(3, -28, 0);
  lm.row(56) += Eigen::RowVector3d(-20, -15, 0);
  const auto* def = sim::FindExpression(testing::World().expressions, "cheek_blowing");
  auto start = MakeExpressionStart(Tmpl(), rn.tu.V, def->weights);
  ASSERT_TRUE(start.ok());
  SurfaceIndex index(s.scan.V, s.scan.F);
  auto r = RegisterScan(Tmpl(), index, lm, {}, &*start);
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  Errors e = Measure(r->tu.V, s);
  std::printf("cheek_blowing, wrong landmarks: TU face mean %.3f p95 %.3f landmark max %.3f\n", e.face_mean, e.face_p95,
              e.landmark_max);
  EXPECT_FALSE(r->landmark_used[66]);
  EXPECT_FALSE(r->landmark_used[67]);
  EXPECT_FALSE(r->landmark_used[56]);
  EXPECT_TRUE(r->landmark_used[30]);
  EXPECT_LE(e.face_mean, 0.6);     // the degraded-input tolerance
  EXPECT_LE(e.landmark_max, 2.5);
}

// kBest keeps whichever expression basis the scan supports: a scan made by the transfer basis picks
// it, one made by the offset basis picks that, and each single-basis run fits only its own.
TEST(Register, ExpressionBasisIsTheScansChoice) {
  auto neutral = InSpanScan(19, "neutral", 1);
  Registration rn = RegisterSim(neutral, neutral.scan, neutral.landmarks_mm);
  const auto* def = sim::FindExpression(testing::World().expressions, "mouth_stretch");
  auto start = MakeExpressionStart(Tmpl(), rn.tu.V, def->weights);
  ASSERT_TRUE(start.ok());
  ASSERT_EQ(start->additive.num_modes(), start->model.num_modes());
  // The two bases differ where the mouth opens (mm at the inner lip corners of this subject).
  const Eigen::MatrixXd by_transfer = start->model.Shape(start->model.prior_mean);
  const Eigen::MatrixXd by_offset = start->additive.Shape(start->additive.prior_mean);
  const int corner = Tmpl().landmarks[64];
  std::printf("mouth_stretch, seed 19: the bases' inner lip corners %.2f mm apart\n",
              (by_transfer.row(corner) - by_offset.row(corner)).norm());
  EXPECT_GT((by_transfer.row(corner) - by_offset.row(corner)).norm(), 1.0);
  RegisterOptions o;
  o.nicp.stiffness = {50};  // the basis is chosen before NICP: a short schedule keeps the test quick
  o.nicp.max_iterations = 2;
  // The bases alone: the expression's normal field (RegisterOptions::expression_field_rms_mm) takes
  // up part of the other basis's misfit (0.12-0.14 mm instead of over 0.2), and the choice is the
  // same with it.
  o.expression_field_rms_mm = 0;
  for (const auto* made : {&by_transfer, &by_offset}) {
    const bool transfer = made == &by_transfer;
    SurfaceIndex index(*made, Tmpl().mesh.F);  // the model's own shape as the scan
    o.expression_basis = ExpressionBasis::kBest;
    auto r = RegisterScan(Tmpl(), index, Tmpl().LandmarkPositions(*made), o, &*start);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    std::printf("made by the %s basis: misfit transfer %.3f, additive %.3f mm\n", transfer ? "transfer" : "offset",
                r->expression_misfit_transfer_mm, r->expression_misfit_additive_mm);
    EXPECT_EQ(r->expression_basis, transfer ? "transfer" : "additive");
    // (Its own basis reaches it up to the pose, which rigid ICP takes from the transfer start.)
    EXPECT_LT(transfer ? r->expression_misfit_transfer_mm : r->expression_misfit_additive_mm, 0.1);
    EXPECT_GT(transfer ? r->expression_misfit_additive_mm : r->expression_misfit_transfer_mm, 0.2);
    // Asked for the other basis, it fits only that one.
    o.expression_basis = transfer ? ExpressionBasis::kAdditive : ExpressionBasis::kTransfer;
    auto one = RegisterScan(Tmpl(), index, Tmpl().LandmarkPositions(*made), o, &*start);
    ASSERT_TRUE(one.ok());
    EXPECT_EQ(one->expression_basis, ExpressionBasisName(o.expression_basis));
    EXPECT_EQ(one->expression_misfit_transfer_mm < 0, transfer);
    EXPECT_EQ(one->expression_misfit_additive_mm < 0, !transfer);
  }
  // Without an offset basis (a caller's own model), the transfer basis is used whatever is asked.
  ExpressionStart only = *start;
  only.additive = {};
  o.expression_basis = ExpressionBasis::kAdditive;
  SurfaceIndex index(by_offset, Tmpl().mesh.F);
  auto r = RegisterScan(Tmpl(), index, Tmpl().LandmarkPositions(by_offset), o, &only);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->expression_basis, "transfer");
}

TEST(Register, BadInputsAreClearErrors) {
  auto s = InSpanScan(16, "neutral", 1);
  SurfaceIndex index(s.scan.V, s.scan.F);
  auto few = RegisterScan(Tmpl(), index, s.landmarks_mm.topRows(10), {});
  ASSERT_FALSE(few.ok());
  EXPECT_NE(few.error().message.find("68"), std::string::npos);
  Eigen::MatrixXd none = Eigen::MatrixXd::Constant(68, 3, std::nan(""));
  auto missing = RegisterScan(Tmpl(), index, none, {});
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("landmarks"), std::string::npos);
  // Landmarks 500 mm away from the scan: no overlap.
  Eigen::MatrixXd far = s.landmarks_mm.rowwise() + Eigen::RowVector3d(500, 0, 0);
  auto off = RegisterScan(Tmpl(), index, far, {});
  ASSERT_FALSE(off.ok());
  EXPECT_NE(off.error().message.find("overlap"), std::string::npos);
  EXPECT_FALSE(MakeExpressionStart(Tmpl(), s.base_mm.topRows(100), {}).ok());
  EXPECT_FALSE(MakeExpressionStart(Tmpl(), s.base_mm, {{"noSuchShape", 1.0}}).ok());
  RegisterOptions bad;
  bad.nicp.stiffness = {1, 10};
  EXPECT_FALSE(RegisterScan(Tmpl(), index, s.landmarks_mm, bad).ok());
  RegisterOptions no_stride;
  no_stride.rigid_stride = 0;
  EXPECT_FALSE(RegisterScan(Tmpl(), index, s.landmarks_mm, no_stride).ok());
}

}  // namespace
}  // namespace facerig::recon
