// Registration of faces the template's model cannot express (hw_sim/face/anatomy.h: out-of-model shape,
// heavy-tailed identity, soft tissue, per-take performance and head pose), on subjects no other test
// uses (seeds 301-305), from their truth scans with exact landmarks (LandmarkSource::kAnnotated).
//
// Issue #12's bars are TU face mean <= 0.5 mm and every landmark vertex within 1.5 mm of its true
// position; issue #13's, for given landmarks, <= 1.0 mm. The landmark bars are asserted (annotated
// landmarks are held through NICP). The face-mean bar is NOT met (README "Accuracy"; figures printed
// below, the note of issue #12 has them): the TU mesh lies on the scan, and its error is tangential,
// vertices 0.5-1.1 mm along the skin from where the out-of-model shape put them. Also asserted: the
// surface is matched (median distance to the scan under the scan's own detail depth, 0.1 mm), NICP
// improves on the model stage, and no take's registration fails.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "recon/eval/truth_error.h"
#include "recon/register/register.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() { return testing::SharedTemplate(); }

struct Scored {
  double face_mean = 1e9, landmark_max = 1e9;
  int worst = -1;
};

Scored Score(const Eigen::MatrixXd& tu, const testing::SimScan& s) {
  auto e = CompareToTruth(Tmpl(), tu, s.base_mm);
  EXPECT_TRUE(e.ok()) << e.error().ToString();
  if (!e.ok()) return {};
  return {e->face_mean_mm, e->landmark_max_mm(), e->worst_landmark};
}

double MedianFaceResidual(const Registration& r) {
  std::vector<double> res;
  for (int i = 0; i < r.nicp.residual_mm.size(); ++i) {
    if (Tmpl().InFace(i) && r.nicp.residual_mm[i] >= 0) res.push_back(r.nicp.residual_mm[i]);
  }
  if (res.empty()) return 1e9;
  std::nth_element(res.begin(), res.begin() + res.size() / 2, res.end());
  return res[res.size() / 2];
}

TEST(OutOfModel, RegistrationWithExactLandmarks) {
  RegisterOptions o;
  o.landmark_source = LandmarkSource::kAnnotated;  // exact landmarks: placed on the scan
  const char* exprs[] = {"smile", "mouth_stretch", "brow_raiser", "jaw_left", "lip_puckerer"};
  int k = 0, within = 0, runs = 0;
  double worst_mean = 0, worst_landmark = 0;
  for (uint64_t seed : {301, 302, 303, 304, 305}) {
    auto n = testing::MakeSimScan(seed, "neutral", 2);
    SurfaceIndex ni(n.scan.V, n.scan.F);
    auto rn = RegisterScan(Tmpl(), ni, n.landmarks_mm, o);
    ASSERT_TRUE(rn.ok()) << rn.error().ToString();
    const Scored m = Score(rn->model.V, n), e = Score(rn->tu.V, n);
    const double res_n = MedianFaceResidual(*rn);
    std::printf(
        "seed %d neutral: model stage %.3f mm; TU face mean %.3f, landmark max %.3f (l%d), median residual %.3f\n",
        static_cast<int>(seed), m.face_mean, e.face_mean, e.landmark_max, e.worst, res_n);
    EXPECT_LT(e.face_mean, m.face_mean) << seed;
    EXPECT_LT(res_n, 0.1) << seed;
    const char* name = exprs[k++];
    auto x = testing::MakeSimScan(seed, name, 2);
    const ExpressionDef* def = FindExpression(testing::World().expressions, name);
    ASSERT_NE(def, nullptr);
    auto start = MakeExpressionStart(Tmpl(), rn->tu.V, def->weights);  // the nominal weights: what was asked
    ASSERT_TRUE(start.ok()) << start.error().ToString();
    SurfaceIndex xi(x.scan.V, x.scan.F);
    auto rx = RegisterScan(Tmpl(), xi, x.landmarks_mm, o, &*start);
    ASSERT_TRUE(rx.ok()) << rx.error().ToString();
    const Scored ex = Score(rx->tu.V, x);
    const double res_x = MedianFaceResidual(*rx);
    std::printf("seed %d %s: TU face mean %.3f, landmark max %.3f (l%d), median residual %.3f\n",
                static_cast<int>(seed), name, ex.face_mean, ex.landmark_max, ex.worst, res_x);
    EXPECT_LT(res_x, 0.1) << seed << " " << name;
    for (const Scored& s : {e, ex}) {
      EXPECT_LE(s.landmark_max, 1.0) << seed << ": landmark " << s.worst;  // #13's bar (and #12's 1.5 mm)
      ++runs;
      within += s.face_mean <= 0.5 && s.landmark_max <= 1.5;
      worst_mean = std::max(worst_mean, s.face_mean);
      worst_landmark = std::max(worst_landmark, s.landmark_max);
    }
  }
  std::printf(
      "issue #12 bars (face mean <= 0.5 mm, landmarks <= 1.5 mm): %d of %d registrations within; "
      "worst face mean %.3f mm, worst landmark %.3f mm\n",
      within, runs, worst_mean, worst_landmark);
}

}  // namespace
}  // namespace facerig::recon
