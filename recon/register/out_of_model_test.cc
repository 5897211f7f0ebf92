// Registration of faces the template's model cannot express (hw_sim/face/anatomy.h: out-of-model shape,
// heavy-tailed identity, soft tissue, per-take performance and head pose), on subjects no other test
// uses (seeds 301-305), from their truth scans with exact landmarks (LandmarkSource::kAnnotated).
//
// Issue #12's bars are TU face mean <= 0.5 mm and every landmark vertex within 1.5 mm of its true
// position; issue #13's, for given landmarks, face mean <= 0.4 mm, p95 <= 1.0 mm, landmark vertices
// <= 1.0 mm. All are asserted on the 10 registrations (since stop 42's normal field in the shape-model
// stage; figures printed below, README "Accuracy"). Also asserted: the surface is matched (median
// distance to the scan under the scan's own detail depth, 0.1 mm), NICP improves on the model stage,
// and no take's registration fails. The same subjects with detected landmarks:
// triangulate_test's AutoLandmarks.DISABLED_OutOfModelSubjectsRegisterWithinTheBars.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <vector>

#include "hw_sim/face/anatomy.h"
#include "hw_sim/face/dense_mesh.h"
#include "recon/eval/truth_error.h"
#include "recon/geom/subdivide.h"
#include "recon/register/register.h"
#include "recon/scan/degrade.h"
#include "recon/testing/rig_capture.h"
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
  std::vector<uint64_t> seeds{301, 302, 303, 304, 305};
  if (const char* dev = std::getenv("FACERIG_OOM_DEV_SEEDS")) {  // dev seeds (401-415), for tuning
    for (auto& s : seeds) s = s - 301 + std::strtoull(dev, nullptr, 10);
    if (const char* f = std::getenv("FACERIG_OOM_DEV_FIELD"))  // rms,support,spacing (mm)
      std::sscanf(f, "%lf,%lf,%lf", &o.model_field_rms_mm, &o.model_field_support_mm, &o.model_field_spacing_mm);
  }
  // Dev: FACERIG_OOM_DEV_INNER=1 gives the inner points only (the jaw contour 0..16 NaN), as detected
  // landmarks have them.
  const bool inner_only = std::getenv("FACERIG_OOM_DEV_INNER") != nullptr;
  auto given = [&](Eigen::MatrixXd lm) {
    if (inner_only) lm.topRows(17).setConstant(std::nan(""));  // Multi-PIE 0..16
    return lm;
  };
  for (uint64_t seed : seeds) {
    auto n = testing::MakeSimScan(seed, "neutral", 2);
    SurfaceIndex ni(n.scan.V, n.scan.F);
    auto rn = RegisterScan(Tmpl(), ni, given(n.landmarks_mm), o);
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
    auto rx = RegisterScan(Tmpl(), xi, given(x.landmarks_mm), o, &*start);
    ASSERT_TRUE(rx.ok()) << rx.error().ToString();
    const Scored ex = Score(rx->tu.V, x);
    const double res_x = MedianFaceResidual(*rx);
    std::printf("seed %d %s: TU face mean %.3f, p95 %.3f, landmark max %.3f (l%d), median residual %.3f\n",
                static_cast<int>(seed), name, ex.face_mean, ex.face_p95, ex.landmark_max, ex.worst, res_x);
    EXPECT_LT(res_x, 0.1) << seed << " " << name;
    for (const Scored& s : {e, ex}) {
      EXPECT_LE(s.landmark_max, 1.0) << seed << ": landmark " << s.worst;  // #13's bar (and #12's 1.5 mm)
      // #13's face bars (since stop 42's normal field; #12's 0.5 mm follows).
      EXPECT_LE(s.face_mean, 0.4) << seed;
      EXPECT_LE(s.face_p95, 1.0) << seed;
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
// Asserted: no refusal, the unit and the repair, the landmark bar, and since stop 42 the face-mean
// change (+0.011 to +0.048 mm with the model stage's normal field; until then it was only counted:
// 4 of 5 within, seed 305 +0.124; the figures are in README "Accuracy"). Where it came from (dev seeds 401-405,
// FACERIG_OOM_DEV_SEEDS=401): the crop alone, not noise, holes or fins (each under 0.01 mm); the change is spread
// evenly over the face, not at the crop's edge, and starts in the shape-model stage (+0.02-0.04 mm), which fits the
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
    EXPECT_LE(g.face_mean, c.face_mean + 0.1) << seed;  // #13's bar
    within += g.face_mean <= c.face_mean + 0.1;
    worst_gap = std::max(worst_gap, g.face_mean - c.face_mean);
  }
  std::printf(
      "issue #13's degraded-scan bar (face mean within +0.1 mm of the clean scan's): %d of 5 within; worst "
      "change %+.3f mm\n",
      within, worst_gap);
}

// Caps where no camera looks (#13's degraded scans, #15's MVS scans): the truth scans have surface
// everywhere, an MVS scan has none where fewer than two of the rig's cameras see the skin, and its
// surface reconstruction bridges those parts (CapUnseen: a membrane over the nostrils' openings and
// the closed lips). Registered as a scan file of unknown origin, the TU mesh follows the caps into the
// nostrils and the lip junction; told the cameras (RegisterOptions::viewpoints, as recon session does
// for its MVS scans), those vertices give no data. Asserted: with the cameras, #13's degraded-scan bars
// against the clean scan's figures (face mean within +0.1 mm, landmark vertices within 1.1 mm); and
// the cameras help on every seed. The caps come from the rig's design cameras on the dense truth
// scan; registration judges visibility on its own start shape (the model's mean), not on the scan.
TEST(OutOfModel, CapsWhereNoCameraLooks) {
  RegisterOptions o;
  o.landmark_source = LandmarkSource::kAnnotated;
  RegisterOptions with = o;
  for (const RigCamera& c : testing::DesignRigCameras()) with.viewpoints.centres_mm.push_back(c.Center());
  uint64_t first = 301;
  if (const char* dev = std::getenv("FACERIG_OOM_DEV_SEEDS")) first = std::strtoull(dev, nullptr, 10);
  for (uint64_t seed = first; seed < first + 5; ++seed) {
    auto n = testing::MakeSimScan(seed, "neutral", 2);
    SurfaceIndex ni(n.scan.V, n.scan.F);
    auto clean = RegisterScan(Tmpl(), ni, n.landmarks_mm, o);
    ASSERT_TRUE(clean.ok()) << clean.error().ToString();
    std::vector<int> capped;
    auto cap = CapUnseen(n.scan, with.viewpoints, {}, &capped);
    ASSERT_TRUE(cap.ok()) << cap.error().ToString();
    SurfaceIndex ci(cap->V, cap->F);
    auto blind = RegisterScan(Tmpl(), ci, n.landmarks_mm, o);
    auto seeing = RegisterScan(Tmpl(), ci, n.landmarks_mm, with);
    ASSERT_TRUE(blind.ok() && seeing.ok()) << seed;
    EXPECT_GT(seeing->unobserved_face_vertices, 0);
    EXPECT_EQ(blind->unobserved_face_vertices, 0);
    EXPECT_TRUE(blind->observed.empty());
    ASSERT_EQ(seeing->observed.size(), static_cast<size_t>(Tmpl().num_vertices()));
    int unseen = 0;  // not measured: no residual, no correspondence
    for (int i = 0; i < Tmpl().num_vertices(); ++i) {
      if (seeing->observed[i]) continue;
      unseen += Tmpl().InFace(i);
      EXPECT_EQ(seeing->nicp.residual_mm[i], -1) << i;
      EXPECT_EQ(seeing->nicp.inlier[i], 0) << i;
    }
    EXPECT_EQ(unseen, seeing->unobserved_face_vertices);
    const Scored c = Score(clean->tu.V, n), b = Score(blind->tu.V, n), w = Score(seeing->tu.V, n);
    std::printf(
        "seed %d neutral, %zu of %lld scan vertices capped, %d face vertices unseen: clean face mean %.3f; capped "
        "%.3f, with the cameras %.3f (%+.3f), landmark max %.3f (l%d)\n",
        static_cast<int>(seed), capped.size(), static_cast<long long>(n.scan.V.rows()),
        seeing->unobserved_face_vertices, c.face_mean, b.face_mean, w.face_mean, w.face_mean - c.face_mean,
        w.landmark_max, w.worst);
    EXPECT_LE(w.face_mean, c.face_mean + 0.1) << seed;  // #13's degraded-scan bar
    EXPECT_LE(w.landmark_max, 1.1) << seed << ": landmark " << w.worst;
    EXPECT_LT(w.face_mean, b.face_mean) << seed;
  }
}

// Development only (seeds FACERIG_OOM_DEV_SEEDS .. + FACERIG_OOM_DEV_COUNT, default 401..403; never
// the test's seeds): where the TU error of an exact-landmark registration of a neutral lies.
//   - default: in the subject's unposed frame (SubjectShapeMm: no per-take noise, so figures there are
//     approximate) e = TU - truth is split along the truth's normal and the skin, binned by distance to
//     the nearest landmark, and fitted by the identity modes plus a rigid motion (what a coefficient
//     error explains); T = the tangential part of the simulator's out-of-model field D (anatomy.h)
//     relative to the subject's own surface, the part no geometry shows (e_t ~ -T would mean the
//     rest is that field); two estimators that move a mode combination along its normals onto the
//     true surface (true coefficients, and the model stage's);
//   - FACERIG_OOM_DEV_NICP: non-rigid ICP alone from the truth, from the subject's true mode
//     combination and from the model stage; how far the smoothing moves the control vertices;
//   - FACERIG_OOM_DEV_BRIEF: the model stage's and the TU mesh's face means only.
// This is how the subdivision's tangential offset (hw_sim/face/dense_mesh.h) was found.
TEST(OutOfModel, DISABLED_WhereTheErrorLies) {
  const char* env = std::getenv("FACERIG_OOM_DEV_SEEDS");
  const uint64_t first = env ? std::strtoull(env, nullptr, 10) : 401;
  RegisterOptions o;
  o.landmark_source = LandmarkSource::kAnnotated;
  if (const char* b = std::getenv("FACERIG_OOM_DEV_FIELD")) {  // rms,support,spacing (mm)
    std::sscanf(b, "%lf,%lf,%lf", &o.model_field_rms_mm, &o.model_field_support_mm, &o.model_field_spacing_mm);
  }
  const auto& w = testing::World();
  const sim::RestFrame rest = sim::MakeRestFrame(w.model);
  const char* count_env = std::getenv("FACERIG_OOM_DEV_COUNT");
  const uint64_t count = count_env ? std::strtoull(count_env, nullptr, 10) : 3;
  for (uint64_t seed = first; seed < first + count; ++seed) {
    auto n = testing::MakeSimScan(seed, "neutral", 2);
    SurfaceIndex ni(n.scan.V, n.scan.F);
    auto rn = RegisterScan(Tmpl(), ni, n.landmarks_mm, o);
    ASSERT_TRUE(rn.ok());
    if (std::getenv("FACERIG_OOM_DEV_NICP")) {
      // NICP alone from better starts: the truth itself, and the subject's true mode combination.
      const Eigen::MatrixXd U0 = testing::SubjectShapeMm(seed, {}, 2);
      std::vector<int> fv;
      for (int v = 0; v < Tmpl().num_vertices(); ++v)
        if (Tmpl().InFace(v)) fv.push_back(v);
      Eigen::MatrixXd A(fv.size(), 3), B(fv.size(), 3);
      for (size_t k = 0; k < fv.size(); ++k) {
        A.row(k) = U0.row(fv[k]);
        B.row(k) = n.base_mm.row(fv[k]);
      }
      const Similarity to_scan = FitSimilarity(A, B, {}, false);
      const sim::Subject subj = sim::MakeSubject(seed, static_cast<int>(w.model.identity.size()));
      Eigen::MatrixXd Mt = w.model.neutral.topRows(Tmpl().num_vertices()).cast<double>();
      for (size_t j = 0; j < w.model.identity.size() && j < static_cast<size_t>(subj.identity.size()); ++j)
        Mt += subj.identity[j] * w.model.identity[j].topRows(Tmpl().num_vertices()).cast<double>();
      Mt *= 10.0;
      {
        // Where Loop subdivision (hw_sim's dense skin, 2 levels) moves the control vertices of the
        // subject's mode combination: the simulator's true TU vertex is that moved position.
        const Eigen::SparseMatrix<double> P = LoopVertexOperator(Tmpl().mesh.F, Tmpl().num_vertices(), 2);
        const Eigen::MatrixXd L = P * Mt;
        const Eigen::MatrixXd NL = sim::VertexNormals(L, Tmpl().mesh.F);
        double dn = 0, dt = 0, dm = 0;
        for (int v : fv) {
          const Eigen::Vector3d d = (L.row(v) - Mt.row(v)).transpose(), nn = NL.row(v).transpose().normalized();
          dn += d.dot(nn) * d.dot(nn);
          dt += (d - d.dot(nn) * nn).squaredNorm();
          dm += (d - d.dot(nn) * nn).norm();
        }
        std::printf("seed %d Loop's move of the control vertices: rms normal %.3f, tangential %.3f (mean %.3f)\n",
                    static_cast<int>(seed), std::sqrt(dn / fv.size()), std::sqrt(dt / fv.size()), dm / fv.size());
      }
      {
        // The other convention: the true TU vertex where the control vertex's normal meets the skin
        // (dense base: out-of-model field included, detail not).
        const Eigen::MatrixXd Mp = to_scan.Apply(Mt);
        const Eigen::MatrixXd NM = sim::VertexNormals(Mp, Tmpl().mesh.F);
        const SurfaceIndex skin(n.dense.base, n.dense.triangles);
        Eigen::MatrixXd alt = n.base_mm;
        int hit = 0;
        for (int v : fv) {
          SurfacePoint sp = skin.RayBothWays(Mp.row(v).transpose(), NM.row(v).transpose().normalized(), 8.0);
          if (sp.found) {
            alt.row(v) = sp.point.transpose();
            ++hit;
          }
        }
        double d_alt = 0, e_tu = 0, e_model = 0;
        for (int v : fv) {
          d_alt += (alt.row(v) - n.base_mm.row(v)).norm();
          e_tu += (rn->tu.V.row(v) - alt.row(v)).norm();
          e_model += (rn->model.V.row(v) - alt.row(v)).norm();
        }
        const double m = static_cast<double>(fv.size());
        std::printf(
            "seed %d normal-ray truth (%d of %zu hit): %.3f from the Loop truth; TU %.3f from it (model %.3f)\n",
            static_cast<int>(seed), hit, fv.size(), d_alt / m, e_tu / m, e_model / m);
      }
      for (const char* from : {"truth", "true c", "model stage"}) {
        const std::string f = from;
        const Eigen::MatrixXd V0 = f == "truth" ? n.base_mm : f == "true c" ? to_scan.Apply(Mt) : rn->model.V;
        NicpInput in;
        in.V = &V0;
        in.F = &Tmpl().mesh.F;
        in.scan = &ni;
        in.vertex_weight.resize(Tmpl().num_vertices());
        for (int i = 0; i < Tmpl().num_vertices(); ++i) in.vertex_weight[i] = Tmpl().InFace(i) ? 1.0 : 0.5;
        in.landmark_targets.resize(68, 3);
        in.landmark_weights.resize(68);
        for (int l = 0; l < 68; ++l) {
          in.landmark_vertices.push_back(Tmpl().landmarks[l]);
          in.landmark_targets.row(l) = n.landmarks_mm.row(l);
          in.landmark_weights[l] = l <= 16 ? 0.2 : 1.0;
        }
        NicpOptions no = o.nicp;
        no.landmark_final = no.landmark_weight;
        auto r = NonRigidIcp(in, no);
        ASSERT_TRUE(r.ok());
        std::printf("seed %d NICP from %s: start %.3f, end %.3f\n", static_cast<int>(seed), from,
                    Score(V0, n).face_mean, Score(r->V, n).face_mean);
      }
      continue;
    }
    if (std::getenv("FACERIG_OOM_DEV_BRIEF")) {
      std::printf("seed %d: model stage %.3f, TU %.3f\n", static_cast<int>(seed), Score(rn->model.V, n).face_mean,
                  Score(rn->tu.V, n).face_mean);
      continue;
    }
    const Eigen::MatrixXd U = testing::SubjectShapeMm(seed, {}, 2);
    const Eigen::MatrixXd NU = sim::VertexNormals(U, Tmpl().mesh.F);
    const sim::Subject subj = sim::MakeSubject(seed, static_cast<int>(w.model.identity.size()));
    const sim::Anatomy anat = sim::MakeAnatomy(w.model, rest, subj);
    const Eigen::MatrixXd D = sim::EvaluateBumps(anat.shape, rest.V, rest.N);
    std::vector<int> face;
    for (int v = 0; v < Tmpl().num_vertices(); ++v)
      if (Tmpl().InFace(v)) face.push_back(v);
    Eigen::MatrixXd A(face.size(), 3), B(face.size(), 3);
    for (size_t k = 0; k < face.size(); ++k) {
      A.row(k) = n.base_mm.row(face[k]);
      B.row(k) = U.row(face[k]);
    }
    const Similarity to_u = FitSimilarity(A, B, {}, false);
    // Estimators that move each vertex of a mode combination along its own normal onto the true
    // surface: with the true coefficients (the geometric floor) and with the model stage's.
    const SurfaceIndex truth_surface(U, Tmpl().mesh.F);
    auto project = [&](const Eigen::MatrixXd& P) {
      const Eigen::MatrixXd NP = sim::VertexNormals(P, Tmpl().mesh.F);
      std::vector<Eigen::Vector3d> from, dir;
      for (int v = 0; v < P.rows(); ++v) {
        const Eigen::Vector3d nn = NP.row(v).transpose().normalized();
        from.push_back(P.row(v).transpose() - 6.0 * nn);
        dir.push_back(nn);
      }
      std::vector<SurfacePoint> hits;
      truth_surface.Rays(from, dir, 0, 12.0, &hits);
      Eigen::MatrixXd Q = P;
      for (int v = 0; v < P.rows(); ++v)
        if (hits[v].found) Q.row(v) = hits[v].point.transpose();
      return Q;
    };
    Eigen::MatrixXd Mtrue = w.model.neutral.topRows(Tmpl().num_vertices()).cast<double>();
    for (size_t j = 0; j < w.model.identity.size() && j < static_cast<size_t>(subj.identity.size()); ++j)
      Mtrue += subj.identity[j] * w.model.identity[j].topRows(Tmpl().num_vertices()).cast<double>();
    Mtrue *= 10.0;
    const Eigen::MatrixXd floor_est = project(Mtrue), model_proj = project(to_u.Apply(rn->model.V));
    for (const char* stage : {"model", "tu", "true c + normals", "model + normals"}) {
      const std::string st = stage;
      const Eigen::MatrixXd X = st == "tu"                 ? to_u.Apply(rn->tu.V)
                                : st == "model"            ? to_u.Apply(rn->model.V)
                                : st == "true c + normals" ? floor_est
                                                           : model_proj;
      double mean = 0, en = 0, et = 0, tt = 0, ett = 0, tr = 0, dn_rest = 0;
      for (int v : face) {
        const Eigen::Vector3d e = (X.row(v) - U.row(v)).transpose(), nu = NU.row(v).transpose().normalized();
        const Eigen::Vector3d d = D.row(v).transpose();
        const Eigen::Vector3d e_t = e - e.dot(nu) * nu, T = d - d.dot(nu) * nu;
        const Eigen::Vector3d nr = rest.N.row(v).transpose().normalized();
        mean += e.norm();
        en += e.dot(nu) * e.dot(nu);
        et += e_t.squaredNorm();
        tt += T.squaredNorm();
        ett += (e_t + T).squaredNorm();
        tr += (d - d.dot(nr) * nr).squaredNorm();
        dn_rest += (T - (d - d.dot(nr) * nr)).squaredNorm();
      }
      // By distance (template rest frame) to the nearest landmark vertex.
      const double edges[] = {0, 8, 16, 24, 32, 48, 1e9};
      double bs[6] = {0}, bt[6] = {0}, bn[6] = {0};
      int bc[6] = {0};
      for (int v : face) {
        double dmin = 1e9;
        for (int l = 0; l < 68; ++l)
          dmin = std::min(dmin, (Tmpl().mesh.V.row(v) - Tmpl().mesh.V.row(Tmpl().landmarks[l])).norm());
        int b = 0;
        while (dmin >= edges[b + 1]) ++b;
        const Eigen::Vector3d e = (X.row(v) - U.row(v)).transpose(), nu = NU.row(v).transpose().normalized();
        bs[b] += e.norm();
        bn[b] += e.dot(nu) * e.dot(nu);
        bt[b] += (e - e.dot(nu) * nu).squaredNorm();
        ++bc[b];
      }
      for (int b = 0; b < 6; ++b)
        std::printf("    landmark distance %2.0f-%2.0f mm: %4d vertices, mean %.3f, rms normal %.3f tangential %.3f\n",
                    edges[b], std::min(edges[b + 1], 99.0), bc[b], bs[b] / std::max(1, bc[b]),
                    std::sqrt(bn[b] / std::max(1, bc[b])), std::sqrt(bt[b] / std::max(1, bc[b])));
      {
        // How much of e the identity modes (and a rigid motion) explain: e in their span is a
        // coefficient error, not the out-of-model field.
        const int K = static_cast<int>(w.model.identity.size());
        Eigen::MatrixXd M(3 * face.size(), K + 6);
        Eigen::VectorXd ev(3 * face.size());
        const Eigen::Vector3d c0 = B.colwise().mean().transpose();
        for (size_t k = 0; k < face.size(); ++k) {
          const int v = face[k];
          for (int j = 0; j < K; ++j)
            M.block(3 * k, j, 3, 1) = 10.0 * w.model.identity[j].row(v).transpose().cast<double>();
          const Eigen::Vector3d p = U.row(v).transpose() - c0;
          M.block(3 * k, K, 3, 3) = Eigen::Matrix3d::Identity();
          M.block(3 * k, K + 3, 3, 1) = Eigen::Vector3d(0, -p.z(), p.y());
          M.block(3 * k, K + 4, 3, 1) = Eigen::Vector3d(p.z(), 0, -p.x());
          M.block(3 * k, K + 5, 3, 1) = Eigen::Vector3d(-p.y(), p.x(), 0);
          ev.segment<3>(3 * k) = (X.row(v) - U.row(v)).transpose();
        }
        const Eigen::VectorXd a = M.colPivHouseholderQr().solve(ev);
        const Eigen::VectorXd r = ev - M * a;
        const Eigen::VectorXd ar = M.rightCols(6).colPivHouseholderQr().solve(ev);
        const Eigen::VectorXd rr = ev - M.rightCols(6) * ar;
        double mr = 0, mrr = 0;
        for (size_t k = 0; k < face.size(); ++k) {
          mr += r.segment<3>(3 * k).norm();
          mrr += rr.segment<3>(3 * k).norm();
        }
        std::printf("    after a rigid motion: face mean %.3f; after modes + rigid: %.3f (|coefficient error| %.2f)\n",
                    mrr / face.size(), mr / face.size(), a.head(K).norm());
      }
      const double m = static_cast<double>(face.size());
      std::printf(
          "seed %d %s: face mean %.3f; rms normal %.3f, tangential %.3f; sim's tangential T %.3f (of it along the "
          "rest normal's tilt %.3f, the bumps' own %.3f); |e_t + T| %.3f\n",
          static_cast<int>(seed), stage, mean / m, std::sqrt(en / m), std::sqrt(et / m), std::sqrt(tt / m),
          std::sqrt(dn_rest / m), std::sqrt(tr / m), std::sqrt(ett / m));
    }
  }
}

}  // namespace
}  // namespace facerig::recon
