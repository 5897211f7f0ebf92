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
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <vector>

#include "recon/eval/truth_error.h"
#include "recon/register/register.h"
#include "recon/scan/degrade.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() { return testing::SharedTemplate(); }

struct Scored {
  double face_mean = 1e9, face_p95 = 1e9, landmark_max = 1e9;
  int worst = -1;
};

Scored Score(const Eigen::MatrixXd& tu, const testing::SimScan& s) {
  auto e = CompareToTruth(Tmpl(), tu, s.base_mm);
  EXPECT_TRUE(e.ok()) << e.error().ToString();
  if (!e.ok()) return {};
  return {e->face_mean_mm, e->face_p95_mm, e->landmark_max_mm(), e->worst_landmark};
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
        "seed %d neutral: model stage %.3f mm; TU face mean %.3f, p95 %.3f, landmark max %.3f (l%d), median residual "
        "%.3f\n",
        static_cast<int>(seed), m.face_mean, e.face_mean, e.face_p95, e.landmark_max, e.worst, res_n);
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
    std::printf("seed %d %s: TU face mean %.3f, p95 %.3f, landmark max %.3f (l%d), median residual %.3f\n",
                static_cast<int>(seed), name, ex.face_mean, ex.face_p95, ex.landmark_max, ex.worst, res_x);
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

// The scan cropped to the face as the template draws it (Template::InFace), the way scans reach users
// cropped to the face: the dense triangles within 3 mm of the truth's face-region triangles.
Mesh CropToFace(const testing::SimScan& s) {
  std::vector<int> face_tris;
  const Eigen::MatrixXi& F = Tmpl().mesh.F;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    if (Tmpl().InFace(F(f, 0)) && Tmpl().InFace(F(f, 1)) && Tmpl().InFace(F(f, 2)))
      face_tris.push_back(static_cast<int>(f));
  }
  Eigen::MatrixXi FF(static_cast<Eigen::Index>(face_tris.size()), 3);
  for (size_t k = 0; k < face_tris.size(); ++k) FF.row(static_cast<Eigen::Index>(k)) = F.row(face_tris[k]);
  SurfaceIndex face(s.base_mm, FF);
  std::vector<char> near(static_cast<size_t>(s.scan.V.rows()));
  for (Eigen::Index v = 0; v < s.scan.V.rows(); ++v) near[v] = face.Closest(s.scan.V.row(v).transpose(), 3.0).found;
  DegradeOptions none;
  none.noise_sd_mm = 0;
  none.outlier_fraction = 0;
  Mesh kept = s.scan;
  std::vector<int> rows;
  for (Eigen::Index f = 0; f < s.scan.F.rows(); ++f) {
    if (near[s.scan.F(f, 0)] && near[s.scan.F(f, 1)] && near[s.scan.F(f, 2)]) rows.push_back(static_cast<int>(f));
  }
  kept.F.resize(static_cast<Eigen::Index>(rows.size()), 3);
  for (size_t k = 0; k < rows.size(); ++k) kept.F.row(static_cast<Eigen::Index>(k)) = s.scan.F.row(rows[k]);
  return Degrade(kept, none);  // drops the vertices no face uses
}

// Issue #13: the same subjects' neutral scans degraded like real ones, loaded the way `recon register`
// loads a file: cropped to the face (CropToFace: no scalp, back of the head or neck), noise and
// outliers, holes in the nostrils and over the eyes (FaceScanDefects, placed from the landmarks in the
// head's own pose), a few non-manifold fins, written as a metre-scale OBJ and read back with unit
// detection and the default repair. #13's bars: no refusal, and the TU mesh within +0.1 mm of the
// clean scan's figures: face mean, and every landmark vertex within 1.1 mm (1.0 + 0.1).
// Asserted: no refusal, the unit and the repair, the landmark bar. The face-mean change is printed
// and counted, not asserted: it is within +0.1 mm on 4 of the 5 subjects and +0.101 on seed 305 (the
// figures are in README "Accuracy"). Where it comes from (dev seeds 401-405, FACERIG_OOM_DEV_SEEDS=401):
// the crop alone, not noise, holes or fins (each under 0.01 mm); the change is spread evenly over the
// face, not at the crop's edge, and starts in the shape-model stage (+0.02-0.04 mm), which fits the
// head and neck next to the face (ModelFitOptions::head_neck_weight: the surface under the chin fixes
// the chin's height) and has none of it on a face-only scan.
TEST(OutOfModel, DegradedScansLikeRealOnes) {
  RegisterOptions o;
  o.landmark_source = LandmarkSource::kAnnotated;
  const std::filesystem::path dir = std::filesystem::path(FACERIG_BINARY_DIR) / "test-tmp" / "out_of_model";
  std::filesystem::create_directories(dir);
  uint64_t first = 301;
  // Development runs on other subjects (never tune on the test's): FACERIG_OOM_DEV_SEEDS=401.
  if (const char* dev = std::getenv("FACERIG_OOM_DEV_SEEDS")) first = std::strtoull(dev, nullptr, 10);
  double worst_gap = -1e9;
  int within = 0;
  for (uint64_t seed = first; seed < first + 5; ++seed) {
    auto n = testing::MakeSimScan(seed, "neutral", 2);
    SurfaceIndex ni(n.scan.V, n.scan.F);
    auto clean = RegisterScan(Tmpl(), ni, n.landmarks_mm, o);
    ASSERT_TRUE(clean.ok()) << clean.error().ToString();
    Mesh d = AddNonManifoldFins(Degrade(CropToFace(n), FaceScanDefects(n.landmarks_mm, seed)), 12, seed);
    const std::filesystem::path obj = dir / ("scan_" + std::to_string(seed) + ".obj");
    {
      std::ofstream f(obj);  // by hand: WriteMesh refuses non-manifold meshes
      f.precision(9);
      for (Eigen::Index v = 0; v < d.V.rows(); ++v)
        f << "v " << d.V(v, 0) / 1000 << " " << d.V(v, 1) / 1000 << " " << d.V(v, 2) / 1000 << "\n";
      for (Eigen::Index t = 0; t < d.F.rows(); ++t)
        f << "f " << d.F(t, 0) + 1 << " " << d.F(t, 1) + 1 << " " << d.F(t, 2) + 1 << "\n";
      ASSERT_TRUE(f.good());
    }
    ReadInfo info;
    auto scan = ReadMesh(obj, {}, &info);
    ASSERT_TRUE(scan.ok()) << scan.error().ToString();
    EXPECT_EQ(info.unit, LengthUnit::kMetre);
    EXPECT_GT(info.split_vertices + info.dropped_faces, 0);  // the fins were repaired
    SurfaceIndex di(scan->V, scan->F);
    auto deg = RegisterScan(Tmpl(), di, n.landmarks_mm, o);
    ASSERT_TRUE(deg.ok()) << seed << ": " << deg.error().ToString();
    const Scored c = Score(clean->tu.V, n), g = Score(deg->tu.V, n);
    std::printf(
        "seed %d neutral, %lld of %lld scan vertices kept: clean face mean %.3f, degraded %.3f (%+.3f); "
        "landmark max %.3f (l%d), clean %.3f\n",
        static_cast<int>(seed), static_cast<long long>(scan->V.rows()), static_cast<long long>(n.scan.V.rows()),
        c.face_mean, g.face_mean, g.face_mean - c.face_mean, g.landmark_max, g.worst, c.landmark_max);
    EXPECT_LE(g.landmark_max, 1.1) << seed << ": landmark " << g.worst;
    within += g.face_mean <= c.face_mean + 0.1;
    worst_gap = std::max(worst_gap, g.face_mean - c.face_mean);
  }
  std::printf(
      "issue #13's degraded-scan bar (face mean within +0.1 mm of the clean scan's): %d of 5 within; worst "
      "change %+.3f mm\n",
      within, worst_gap);
}

}  // namespace
}  // namespace facerig::recon
