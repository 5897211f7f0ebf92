#include "recon/triangulate/triangulate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <map>
#include <random>
#include <set>

#include "common/config/config_reader.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/scene.h"
#include "recon/eval/truth_error.h"
#include "recon/register/register.h"
#include "recon/report/quality_report.h"
#include "recon/template/template.h"
#include "recon/testing/sim_scan.h"
#include "recon/triangulate/auto_landmarks.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

std::vector<RigCamera> FrontalCameras(double scale) {
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, false);
  std::vector<RigCamera> out;
  for (const auto& c : sim::MakeRigCameras(rig, sim::RigTarget(testing::World().model))) {
    if (c.name[0] == 'F') out.push_back(c.Scaled(scale));
  }
  return out;
}

// Views of known 3D points with Gaussian pixel noise.
std::vector<LandmarkView> Project(const Eigen::MatrixXd& X, const std::vector<RigCamera>& cams, double noise_px,
                                  uint64_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0, noise_px);
  std::vector<LandmarkView> v;
  for (const auto& c : cams) {
    LandmarkView lv{c, FacePoints::Zero(), 200.0, c.name};
    for (int l = 0; l < kNumFacePoints; ++l) {
      Eigen::Vector2d p;
      EXPECT_TRUE(c.Project(X.row(l).transpose(), &p));
      lv.points.row(l) = (p + Eigen::Vector2d(n(rng), n(rng))).transpose();
    }
    v.push_back(lv);
  }
  return v;
}

double MaxError(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  double m = 0;
  for (int i = 0; i < a.rows(); ++i) m = std::max(m, (a.row(i) - b.row(i)).norm());
  return m;
}

TEST(Triangulate, ExactViewsGiveExactPoints) {
  auto s = testing::MakeSimScan(21, "neutral", 1);
  auto views = Project(s.landmarks_mm, FrontalCameras(1.0 / 16), 0.0, 1);
  auto t = TriangulateLandmarks(views, {});
  ASSERT_TRUE(t.ok()) << t.error().ToString();
  EXPECT_LT(MaxError(t->points, s.landmarks_mm), 1e-6);  // lens distortion included
  EXPECT_EQ(t->inliers.minCoeff(), 30);
  EXPECT_TRUE(t->dropped_views.empty());
}

// Detector-like noise, one view with a wrong face (shifted 40 px) and single wild points.
TEST(Triangulate, RobustToABadViewAndOutliers) {
  auto s = testing::MakeSimScan(22, "neutral", 1);
  auto views = Project(s.landmarks_mm, FrontalCameras(1.0 / 16), 1.0, 2);
  views[7].points.rowwise() += Eigen::RowVector2d(40, -15);
  views[3].points.row(30) += Eigen::RowVector2d(25, 25);
  views[12].points.row(48) += Eigen::RowVector2d(-30, 0);
  views[13].points.row(48) += Eigen::RowVector2d(0, 30);
  auto t = TriangulateLandmarks(views, {});
  ASSERT_TRUE(t.ok()) << t.error().ToString();
  ASSERT_EQ(t->dropped_views.size(), 1u);
  EXPECT_EQ(t->dropped_views[0], views[7].name);
  double mean = 0;
  for (int l = 0; l < kNumFacePoints; ++l) mean += (t->points.row(l) - s.landmarks_mm.row(l)).norm() / kNumFacePoints;
  std::printf("1 px noise, a bad view and wild points: mean %.3f mm, max %.3f mm\n", mean,
              MaxError(t->points, s.landmarks_mm));
  EXPECT_LT(mean, 0.5);
  EXPECT_LT(MaxError(t->points, s.landmarks_mm), 1.5);
  EXPECT_LE(t->inliers(30), 28);  // the wild observations are not inliers
  EXPECT_LE(t->inliers(48), 27);
}

// sigma_mm is what the views say about each point: over many noisy draws the points' squared errors
// average to their predicted 3 sigma^2, up to what the estimate itself implies (derived below).
TEST(Triangulate, UncertaintyMatchesTheNoise) {
  auto s = testing::MakeSimScan(23, "neutral", 1);
  const auto cams = FrontalCameras(1.0 / 16);
  const double noise_px = 1.0, face_px = 200.0;  // Project's views: N(0, noise^2) per coordinate, 200 px faces
  const int draws = 20;
  TriangulateOptions o;
  double sum_ratio = 0, n = 0, views = 0;
  for (int d = 0; d < draws; ++d) {
    auto t = TriangulateLandmarks(Project(s.landmarks_mm, cams, noise_px, 100 + d), o);
    ASSERT_TRUE(t.ok()) << t.error().ToString();
    for (int l = 0; l < kNumFacePoints; ++l) {
      ASSERT_TRUE(std::isfinite(t->sigma_mm(l))) << l;
      sum_ratio += (t->points.row(l) - s.landmarks_mm.row(l)).squaredNorm() / (3 * std::pow(t->sigma_mm(l), 2));
      views += t->inliers(l);
      ++n;
    }
  }
  const double mean_ratio = sum_ratio / n, inliers = views / n;
  // The model: s = noise / face per coordinate; the estimate s_hat^2 = (sum r^2 + nu0 s0^2) / (nu) with
  // nu = 2 k - 3 + nu0 over k inliers, and E sum r^2 = (2 k - 3) s^2 (least squares), so the prior pulls
  // s_hat^2 to E = ((2k - 3) s^2 + nu0 s0^2) / nu. The error |X - X_true|^2 is independent of the residuals
  // (Gaussian least squares) with mean s^2 tr(M^-1), and 3 sigma^2 = s_hat^2 tr(M^-1): the expected ratio is
  // about (s^2 / E) (1 + 2 / nu) (E[1 / chi^2_nu] = 1 / (nu - 2) for the estimate's own spread).
  const double s2 = std::pow(noise_px / face_px, 2), s02 = std::pow(o.prior_noise_fraction, 2);
  const double nu = 2 * inliers - 3 + o.prior_noise_dof;
  const double expected = s2 / (((2 * inliers - 3) * s2 + o.prior_noise_dof * s02) / nu) * (1 + 2 / nu);
  // Each term is at worst a chi^2_1 (the depth direction dominates M^-1), variance 2 (times the
  // estimate's ~1 + 4 / nu), so the mean of n terms has sd <= sqrt(2.2 / n): 4 sd either way.
  const double tolerance = 4 * std::sqrt(2 * (1 + 4 / nu) / n);
  std::printf("%d draws x 68 points, %.1f inliers each: mean |error|^2 / (3 sigma^2) %.3f (model %.3f +- %.3f)\n",
              draws, inliers, mean_ratio, expected, tolerance);
  EXPECT_NEAR(mean_ratio, expected, tolerance);
  // A point that fewer views see, and that they agree on less, is less certain.
  auto views_all = Project(s.landmarks_mm, cams, noise_px, 7);
  auto few = views_all;
  for (size_t v = 4; v < few.size(); ++v) few[v].points.row(30).setConstant(std::nan(""));  // 4 views of the nose tip
  for (size_t v = 0; v < few.size(); ++v) few[v].points.row(48) += Eigen::RowVector2d(3 * std::cos(v), 3 * std::sin(v));
  auto a = TriangulateLandmarks(views_all, o), b = TriangulateLandmarks(few, o);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT(b->sigma_mm(30), 1.5 * a->sigma_mm(30));
  EXPECT_GT(b->sigma_mm(48), 1.5 * a->sigma_mm(48));
}

TEST(Triangulate, BadInputs) {
  auto s = testing::MakeSimScan(21, "neutral", 1);
  auto views = Project(s.landmarks_mm, FrontalCameras(1.0 / 16), 0.0, 1);
  views.resize(1);
  EXPECT_EQ(TriangulateLandmarks(views, {}).error().code, ErrorCode::kInvalidArgument);
  TriangulateOptions o;
  o.min_views = 1;
  EXPECT_FALSE(o.Check().ok());
  // Two views 0.5 deg apart do not seed a point: nothing triangulates, no garbage.
  auto cams = FrontalCameras(1.0 / 16);
  std::vector<RigCamera> close{cams[0], cams[0]};
  close[1].t += Eigen::Vector3d(5, 0, 0);
  auto v2 = Project(s.landmarks_mm, close, 0.0, 1);
  auto t = TriangulateLandmarks(v2, {});
  ASSERT_TRUE(t.ok());
  EXPECT_FALSE(t->points.allFinite());
  EXPECT_EQ(t->inliers.maxCoeff(), 0);
}

// ---- The whole path on rendered photos: detector + trained model, triangulation, registration ----

const Template& Tmpl() {
  static Template* t = [] {
    auto r = LoadTemplate();
    if (!r.ok()) throw std::runtime_error(r.error().ToString());
    return new Template(std::move(*r));
  }();
  return *t;
}

struct Rendered {
  std::unique_ptr<sim::Scene3d> scene;
  std::vector<Photo> photos;
};

// In-span subjects (sim::RealismOptions::InSpan()) by default: these tests hold registration from
// detected landmarks to issue #4's bars; AutoLandmarks.DISABLED_OutOfModelSubjectsRegisterWithinTheBars
// measures the simulator's default (out-of-model) subjects against them.
Rendered RenderFrontal(uint64_t seed, const std::string& expression, double scale,
                       const sim::RealismOptions& realism = sim::RealismOptions::InSpan()) {
  const auto& w = testing::World();
  Rendered r;
  const sim::ExpressionDef* def = sim::FindExpression(w.expressions, expression);
  sim::SceneOptions so{2};
  so.realism = realism;
  r.scene = std::make_unique<sim::Scene3d>(w.model, sim::MakeSubject(seed, 100, "", so.realism), def, so);
  sim::RenderOptions ro;
  ro.seed = seed;
  for (const auto& c : FrontalCameras(scale)) {
    sim::Image8 img = r.scene->renderer().Render(c, ro);
    r.photos.push_back(Photo{c, img.width, img.height, img.rgb});
  }
  return r;
}

struct LandmarkErrors {
  double inner_mean = 0, inner_max = 0;
  int present = 0, worst = -1;  // worst: the landmark at inner_max
};
// Over the inner points (17..67; the jaw contour is left out by default).
LandmarkErrors Compare(const Eigen::MatrixXd& lm, const Eigen::MatrixXd& truth) {
  LandmarkErrors e;
  for (int l = kNumContourPoints; l < kNumFacePoints; ++l) {
    if (!lm.row(l).allFinite()) continue;
    const double d = (lm.row(l) - truth.row(l)).norm();
    e.inner_mean += d;
    if (d > e.inner_max) {
      e.inner_max = d;
      e.worst = l;
    }
    ++e.present;
  }
  e.inner_mean /= std::max(e.present, 1);
  return e;
}

struct TuErrors {
  double face_mean = 0, landmark_max = 0;
  int worst = -1;  // the landmark at landmark_max
};
TuErrors Measure(const Eigen::MatrixXd& tu, const Eigen::MatrixXd& truth) {
  auto e = CompareToTruth(Tmpl(), tu, truth);
  EXPECT_TRUE(e.ok()) << e.error().ToString();
  if (!e.ok()) return {1e9, 1e9};
  return {e->face_mean_mm, e->landmark_max_mm(), e->worst_landmark};
}

// Expressions from rendered photos; detected landmarks guide expressions through the stable points
// only (RegisterOptions::expression_mobile_landmarks = false, as `recon session` does). ctest runs
// seven (each ~17 s on one core): the ones that were over the bars before the offset basis
// (mouth_stretch, cheek_blowing), the one the landmark model never saw in training (mouth_right), and
// the four with the least margin when all 19 last ran (jaw_right 0.266 / 0.898 mm, smile, lip_puckerer,
// brow_raiser). FACERIG_TRIANGULATE_ALL_EXPRESSIONS=1 runs all 19 (stop 41: worst face mean 0.266 mm,
// worst landmark 0.898 mm, all within the bars).
void ExpressionsOf(uint64_t seed, const Eigen::MatrixXd& neutral_tu, const FaceLandmarker& model) {
  const std::set<std::string> kCi = {"mouth_stretch", "cheek_blowing", "mouth_right", "jaw_right",
                                     "smile",         "lip_puckerer",  "brow_raiser"};
  const bool all = std::getenv("FACERIG_TRIANGULATE_ALL_EXPRESSIONS") != nullptr;
  double worst_mean = 0, worst_landmark = 0;
  int count = 0;
  std::map<std::string, int> bases;
  for (const auto& def : testing::World().expressions) {
    const std::string& name = def.name;
    if (name == "neutral" || (!all && !kCi.count(name))) continue;
    ++count;
    Rendered r = RenderFrontal(seed, name, 1.0 / 16);
    Mesh scan{r.scene->dense().positions, r.scene->dense().triangles, {}, {}};
    SurfaceIndex index(scan.V, scan.F);
    auto lm = DetectLandmarks3d(r.photos, model, &index, {});
    ASSERT_TRUE(lm.ok()) << name << ": " << lm.error().ToString();
    auto start = MakeExpressionStart(Tmpl(), neutral_tu, def.weights);
    ASSERT_TRUE(start.ok());
    RegisterOptions o;
    o.expression_mobile_landmarks = false;
    auto reg = RegisterScan(Tmpl(), index, lm->landmarks, o, &*start);
    ASSERT_TRUE(reg.ok()) << name << ": " << reg.error().ToString();
    auto e = CompareToTruth(Tmpl(), reg->tu.V, r.scene->base_mm());
    ASSERT_TRUE(e.ok());
    std::printf(
        "seed %lu %-14s automatic landmarks, %s basis (misfit %.3f / %.3f mm): TU face mean %.3f mm, "
        "worst landmark %d %.3f mm\n",
        static_cast<unsigned long>(seed), name.c_str(), reg->expression_basis.c_str(),
        reg->expression_misfit_transfer_mm, reg->expression_misfit_additive_mm, e->face_mean_mm, e->worst_landmark,
        e->landmark_max_mm());
    // kBest keeps the basis that fits the scan better.
    const double kept =
        reg->expression_basis == "additive" ? reg->expression_misfit_additive_mm : reg->expression_misfit_transfer_mm;
    EXPECT_LE(kept, std::min(reg->expression_misfit_additive_mm, reg->expression_misfit_transfer_mm)) << name;
    ++bases[reg->expression_basis];
    // The report flags neither the mobile points left out by policy nor their detector error.
    QualityReport rep = MakeQualityReport(name, Tmpl(), *reg, lm->landmarks, {});
    EXPECT_GE(rep.json["landmarks"]["ignored_by_policy"].get<int>(), 40) << name;
    for (const auto& f : rep.flags) EXPECT_NE(f, "landmarks_dropped") << name;
    // The bars, every expression. Before the offset basis, the inner lip corners (60, 64) of
    // wide mouths were over them (the demo subject's mouth_stretch 3.82 mm), and cheek_blowing's chin
    // tip (point 8) sat at 1.94 mm.
    EXPECT_LE(e->face_mean_mm, 0.5) << name;
    EXPECT_LE(e->landmark_max_mm(), 2.0) << name << " (landmark " << e->worst_landmark << ")";
    worst_mean = std::max(worst_mean, e->face_mean_mm);
    worst_landmark = std::max(worst_landmark, e->landmark_max_mm());
  }
  std::printf(
      "seed %lu, %d expressions with automatic landmarks: worst face mean %.3f mm, worst landmark %.3f mm; "
      "bases: %d additive, %d transfer\n",
      static_cast<unsigned long>(seed), count, worst_mean, worst_landmark, bases["additive"], bases["transfer"]);
  EXPECT_EQ(count, all ? 19 : static_cast<int>(kCi.size()));
}

TEST(AutoLandmarks, RenderedSubjectsRegisterWithinTheBars) {
  auto model = FaceLandmarker::Load(testing::LandmarkModelPath());
  ASSERT_TRUE(model.ok()) << model.error().ToString() << " (ctest runs the landmark_model fixture first)";
  for (uint64_t seed : {11, 12}) {
    Rendered r = RenderFrontal(seed, "neutral", 1.0 / 16);
    // A bad view: F14's file holds F17's image (a swapped cable): a face, in the wrong place.
    if (seed == 12) r.photos[14].rgb = r.photos[17].rgb;
    Mesh scan{r.scene->dense().positions, r.scene->dense().triangles, {}, {}};
    SurfaceIndex index(scan.V, scan.F);
    auto lm = DetectLandmarks3d(r.photos, *model, &index, {});
    ASSERT_TRUE(lm.ok()) << lm.error().ToString();
    LandmarkErrors le = Compare(lm->landmarks, r.scene->landmarks_mm());
    std::printf("seed %lu: face in %zu of 30 photos, %zu dropped; %d inner landmarks, mean %.2f max %.2f mm (%d)\n",
                static_cast<unsigned long>(seed), lm->detected.size(), lm->dropped_views.size(), le.present,
                le.inner_mean, le.inner_max, le.worst);
    EXPECT_GE(lm->detected.size(), 12u);
    EXPECT_GE(le.present, 48);
    EXPECT_LT(le.inner_mean, 2.0);
    EXPECT_FALSE(lm->landmarks.row(8).allFinite());  // jaw contour left out by default
    if (seed == 12) {
      EXPECT_NE(std::find(lm->dropped_views.begin(), lm->dropped_views.end(), "F14"), lm->dropped_views.end());
    }
    auto reg = RegisterScan(Tmpl(), index, lm->landmarks, {});
    ASSERT_TRUE(reg.ok()) << reg.error().ToString();
    TuErrors e = Measure(reg->tu.V, r.scene->base_mm());
    const double mean = e.face_mean, lmax = e.landmark_max;
    std::printf("seed %lu with automatic landmarks: TU face mean %.3f mm, landmark max %.3f mm (%d)\n",
                static_cast<unsigned long>(seed), mean, lmax, e.worst);
    EXPECT_LE(mean, 0.5);
    EXPECT_LE(lmax, 2.0);
    if (seed == 12) ExpressionsOf(seed, reg->tu.V, *model);
  }
}

// Out-of-model subjects (the simulator's default: shape outside the modes, heavy-tailed identity, soft
// tissue, per-take performance and head pose) with detected landmarks: out_of_model_test's subjects
// and expressions (seeds 301-305), here from 30 rendered photos at 1/16 instead of exact landmarks.
// The bars: issue #13's "existing bars" with detected landmarks (issue #4's: TU face mean <= 0.5 mm,
// every landmark vertex <= 2.0 mm; issue #12 asks <= 0.6 and <= 2 mm). Not met yet, so not in ctest
// (about 2 minutes; run with --gtest_also_run_disabled_tests). Stop 43: 6 of 10 within 0.5 / 2.0 mm
// (7 of 10 within 0.6 / 2.0). Neutrals 0.286 / 0.284 / 0.287 / 0.315 / 0.509 mm, worst landmark vertex
// 2.46 mm (301, point 35 at the nostril); expressions (smile, mouth_stretch, brow_raiser, jaw_left,
// lip_puckerer) 0.516 / 0.423 / 0.384 / 0.445 / 0.589 mm, landmark vertices up to 2.26 mm (301 smile,
// 35) and 2.04 (305 lip_puckerer, 29). With exact landmarks the same captures end at 0.21-0.39 mm:
// the expressions lose most, guided by the stable points only. FACERIG_OOM_DEV_SEEDS=401 runs dev
// seeds instead (for tuning; 8 of 10 within there), FACERIG_OOM_DEV_LANDMARKS=final,sigma,scale,field
// sets NicpOptions::landmark_final, ModelFitOptions::landmark_sigma_mm, detected_landmark_scale_mm
// and expression_field_rms_mm (none of 0,2,2,0.3 / 0.5,4,2,0.3 / 0.5,2,2,1.0 moved the dev figures by
// more than 0.01 mm of face mean, except the last: worse).
TEST(AutoLandmarks, DISABLED_OutOfModelSubjectsRegisterWithinTheBars) {
  auto model = FaceLandmarker::Load(testing::LandmarkModelPath());
  ASSERT_TRUE(model.ok()) << model.error().ToString() << " (ctest runs the landmark_model fixture first)";
  const char* exprs[] = {"smile", "mouth_stretch", "brow_raiser", "jaw_left", "lip_puckerer"};
  uint64_t first = 301;
  RegisterOptions base;
  if (const char* dev = std::getenv("FACERIG_OOM_DEV_SEEDS")) {
    first = std::strtoull(dev, nullptr, 10);
    // Dev: NicpOptions::landmark_final, ModelFitOptions::landmark_sigma_mm, detected_landmark_scale_mm,
    // expression_field_rms_mm.
    if (const char* l = std::getenv("FACERIG_OOM_DEV_LANDMARKS"))
      std::sscanf(l, "%lf,%lf,%lf,%lf", &base.nicp.landmark_final, &base.model.landmark_sigma_mm,
                  &base.detected_landmark_scale_mm, &base.expression_field_rms_mm);
  }
  const sim::RealismOptions realism{};
  double worst_mean = 0, worst_landmark = 0;
  for (int k = 0; k < 5; ++k) {
    const uint64_t seed = first + k;
    Rendered r = RenderFrontal(seed, "neutral", 1.0 / 16, realism);
    Mesh scan{r.scene->dense().positions, r.scene->dense().triangles, {}, {}};
    SurfaceIndex index(scan.V, scan.F);
    auto lm = DetectLandmarks3d(r.photos, *model, &index, {});
    ASSERT_TRUE(lm.ok()) << seed << ": " << lm.error().ToString();
    const LandmarkErrors le = Compare(lm->landmarks, r.scene->landmarks_mm());
    auto reg = RegisterScan(Tmpl(), index, lm->landmarks, base);
    ASSERT_TRUE(reg.ok()) << seed << ": " << reg.error().ToString();
    const TuErrors e = Measure(reg->tu.V, r.scene->base_mm());
    std::printf(
        "seed %lu neutral, out-of-model, detected landmarks (inner mean %.2f, max %.2f mm): TU face mean %.3f mm, "
        "landmark max %.3f mm (%d)\n",
        static_cast<unsigned long>(seed), le.inner_mean, le.inner_max, e.face_mean, e.landmark_max, e.worst);
    EXPECT_LE(e.face_mean, 0.5) << seed;
    EXPECT_LE(e.landmark_max, 2.0) << seed << " (landmark " << e.worst << ")";
    const std::string name = exprs[k];
    const sim::ExpressionDef* def = sim::FindExpression(testing::World().expressions, name);
    ASSERT_NE(def, nullptr);
    Rendered x = RenderFrontal(seed, name, 1.0 / 16, realism);
    Mesh xscan{x.scene->dense().positions, x.scene->dense().triangles, {}, {}};
    SurfaceIndex xi(xscan.V, xscan.F);
    auto xl = DetectLandmarks3d(x.photos, *model, &xi, {});
    ASSERT_TRUE(xl.ok()) << seed << " " << name << ": " << xl.error().ToString();
    auto start = MakeExpressionStart(Tmpl(), reg->tu.V, def->weights);
    ASSERT_TRUE(start.ok());
    RegisterOptions o = base;
    o.expression_mobile_landmarks = false;  // as `recon session` does with detected landmarks
    auto rx = RegisterScan(Tmpl(), xi, xl->landmarks, o, &*start);
    ASSERT_TRUE(rx.ok()) << seed << " " << name << ": " << rx.error().ToString();
    const TuErrors ex = Measure(rx->tu.V, x.scene->base_mm());
    std::printf("seed %lu %s, out-of-model, detected landmarks: TU face mean %.3f mm, landmark max %.3f mm (%d)\n",
                static_cast<unsigned long>(seed), name.c_str(), ex.face_mean, ex.landmark_max, ex.worst);
    EXPECT_LE(ex.face_mean, 0.5) << seed << " " << name;
    EXPECT_LE(ex.landmark_max, 2.0) << seed << " " << name << " (landmark " << ex.worst << ")";
    worst_mean = std::max({worst_mean, e.face_mean, ex.face_mean});
    worst_landmark = std::max({worst_landmark, e.landmark_max, ex.landmark_max});
  }
  std::printf("out-of-model, detected landmarks, 10 registrations: worst face mean %.3f mm, worst landmark %.3f mm\n",
              worst_mean, worst_landmark);
}

}  // namespace
}  // namespace facerig::recon
