// The `recon` binary end to end on files (a synthetic scan written as PLY + landmarks JSON; rendered
// photos + calibration for the automatic landmarks).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "common/camera/rig_io.h"
#include "common/config/config_reader.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "common/rig/rig_spec.h"
#include "common/session/store.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/scene.h"
#include "recon/dpmap/dpmap_io.h"
#include "recon/geom/surface_index.h"
#include "recon/landmarks/landmark_file.h"
#include "recon/testing/sim_scan.h"
#include "tests/child_process.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

struct Outcome {
  int code = -1;
  std::string err;
};

// Runs the recon binary with `args` (no shell), capturing its output (logs and errors).
Outcome Recon(std::vector<std::string> args) {
  auto r = facerig::testing::RunChild(FACERIG_RECON_BIN, std::move(args),
                                      fs::path(FACERIG_BINARY_DIR) / "test-tmp/recon_cli/stderr.txt");
  return {r.code, r.output};
}

fs::path Dir() {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp/recon_cli";
  fs::create_directories(d);
  return d;
}

TEST(ReconCli, RegisterDpmapRebuild) {
  // In-span (sim::RealismOptions::InSpan()): the commands' plumbing, held to issue #4's bars.
  auto s = testing::MakeSimScan(51, "neutral", 1, 0, sim::RealismOptions::InSpan());
  // The scan in metres, to exercise unit detection.
  Mesh metres = s.scan;
  // Real scans are often non-manifold: two more triangles on one edge make it a complex edge (4 faces),
  // which the reader repairs by default and the report counts.
  {
    const int a = metres.F(0, 0), b = metres.F(0, 1), n = static_cast<int>(metres.V.rows());
    Eigen::RowVector3d mid = 0.5 * (metres.V.row(a) + metres.V.row(b));
    metres.V.conservativeResize(n + 2, 3);
    metres.V.row(n) = mid + Eigen::RowVector3d(0.5, 0, 0);
    metres.V.row(n + 1) = mid + Eigen::RowVector3d(0, 0.5, 0);
    metres.F.conservativeResize(metres.F.rows() + 2, 3);
    metres.F.row(metres.F.rows() - 2) << a, b, n;
    metres.F.row(metres.F.rows() - 1) << b, a, n + 1;
  }
  metres.V /= 1000;
  {
    // Written by hand: WriteMesh (rightly) writes only meshes it can read back as manifold.
    std::ofstream ply(Dir() / "scan.ply");
    ply << "ply\nformat ascii 1.0\nelement vertex " << metres.V.rows()
        << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << metres.F.rows()
        << "\nproperty list uchar int vertex_indices\nend_header\n";
    ply.precision(9);
    for (int i = 0; i < metres.V.rows(); ++i) ply << metres.V(i, 0) << " " << metres.V(i, 1) << " " << metres.V(i, 2) << "\n";
    for (int f = 0; f < metres.F.rows(); ++f) ply << "3 " << metres.F(f, 0) << " " << metres.F(f, 1) << " " << metres.F(f, 2) << "\n";
    ASSERT_TRUE(ply.good());
  }
  ASSERT_TRUE(WriteLandmarks(Dir() / "lm.json", s.landmarks_mm).ok());
  Outcome r = Recon({"register", "--scan", (Dir() / "scan.ply").string(), "--landmarks", (Dir() / "lm.json").string(),
                 "--out", (Dir() / "neutral").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("read as m (detected"), std::string::npos) << r.err;  // the unit is said in the log
  auto tu = ReadMesh(Dir() / "neutral/tu.obj");
  ASSERT_TRUE(tu.ok()) << tu.error().ToString();
  ASSERT_TRUE(tu->has_uv());
  double err = 0;
  for (int i = 0; i <= 9408; ++i) err += (tu->V.row(i) - s.base_mm.row(i)).norm() / 9409;
  EXPECT_LT(err, 0.5);  // millimetres, in the scan's frame
  std::ifstream rep(Dir() / "neutral/report.json");
  auto j = nlohmann::json::parse(rep);
  EXPECT_TRUE(j["pass"].get<bool>()) << j.dump(1);
  EXPECT_EQ(j["landmark_trust"], "annotated");  // a landmark file is held by default
  EXPECT_EQ(j["stages"]["nicp_vertex_level"], "displacement");  // NICP's default last level
  // Where the time went: the stages add up to no more than the whole.
  double stages = 0;
  for (const char* k : {"landmarks", "rigid", "model", "nicp"}) stages += j["seconds_by_stage"][k].get<double>();
  EXPECT_GT(j["seconds_by_stage"]["nicp"].get<double>(), 0);
  EXPECT_LE(stages, j["seconds"].get<double>());
  EXPECT_LE(j["seconds_by_stage"]["nicp_solves"].get<double>(), j["seconds_by_stage"]["nicp"].get<double>());
  EXPECT_GE(j["scan_input"]["nonmanifold_faces_dropped"].get<int>() +
                j["scan_input"]["nonmanifold_vertices_split"].get<int>(), 1) << j.dump(1);
  EXPECT_NE(r.err.find("repaired"), std::string::npos);  // and the log says so
  // The neutral's reference keeps its departure from the modes (an expression's reference is fitted over
  // it); with the normal field and the follow stage off there is none.
  auto departure = [](const fs::path& f) {
    std::ifstream in(f);
    return nlohmann::json::parse(in).at("departure_mm").get<std::vector<double>>();
  };
  const std::vector<double> dep = departure(Dir() / "neutral/reference.json");
  ASSERT_EQ(dep.size(), 11248u);
  double dep_max = 0;
  for (double v : dep) dep_max = std::max(dep_max, std::abs(v));
  EXPECT_GT(dep_max, 0.01);
  Outcome off =
      Recon({"register", "--scan", (Dir() / "scan.ply").string(), "--landmarks", (Dir() / "lm.json").string(),
             "--reference-field-mm", "0", "--reference-follow-mm", "0", "--out", (Dir() / "neutral_off").string()});
  ASSERT_EQ(off.code, 0) << off.err;
  for (double v : departure(Dir() / "neutral_off/reference.json")) ASSERT_LT(std::abs(v), 1e-6);
  // A scan file of unknown origin is taken as measured everywhere; --observe-generic assumes a frontal
  // rig, and the face vertices it cannot see (nostrils, lip junction: about 1,100 of 9,409) give no data.
  EXPECT_EQ(j["stages"]["unobserved_face_vertices"].get<int>(), 0);
  EXPECT_EQ(j["stages"]["viewpoints"].get<std::string>().rfind("none", 0), 0u) << j["stages"].dump();
  Outcome gen = Recon({"register", "--scan", (Dir() / "scan.ply").string(), "--landmarks", (Dir() / "lm.json").string(),
                       "--observe-generic", "--out", (Dir() / "neutral_generic").string()});
  ASSERT_EQ(gen.code, 0) << gen.err;
  EXPECT_NE(gen.err.find("give no data"), std::string::npos) << gen.err;
  {
    std::ifstream in(Dir() / "neutral_generic/report.json");
    const auto g = nlohmann::json::parse(in);
    EXPECT_GT(g["stages"]["unobserved_face_vertices"].get<int>(), 500);
    EXPECT_LT(g["stages"]["unobserved_face_vertices"].get<int>(), 2000);
    EXPECT_EQ(g["stages"]["viewpoints"], "generic frontal");
  }
  // The cameras that took it (the rig's design, in the scan's frame) do the same from their own places.
  {
    auto cfg = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
    ASSERT_TRUE(cfg.ok());
    ASSERT_TRUE(WriteParamsJson(Dir() / "design.json", sim::NominalRigCameras(ReadRigSpec(*cfg, false),
                                                                              sim::RigTarget(testing::World().model)))
                    .ok());
  }
  Outcome cam = Recon({"register", "--scan", (Dir() / "scan.ply").string(), "--landmarks", (Dir() / "lm.json").string(),
                       "--calibration", (Dir() / "design.json").string(), "--out", (Dir() / "neutral_cams").string()});
  ASSERT_EQ(cam.code, 0) << cam.err;
  {
    std::ifstream in(Dir() / "neutral_cams/report.json");
    const auto g = nlohmann::json::parse(in);
    EXPECT_GT(g["stages"]["unobserved_face_vertices"].get<int>(), 500);
    EXPECT_LT(g["stages"]["unobserved_face_vertices"].get<int>(), 2000);
    EXPECT_EQ(g["stages"]["viewpoints"], "the scan's cameras");
  }
  // --strict-manifold refuses the same file, naming the option.
  Outcome strict = Recon({"register", "--scan", (Dir() / "scan.ply").string(), "--landmarks",
                          (Dir() / "lm.json").string(), "--strict-manifold", "--out", (Dir() / "strict").string()});
  EXPECT_NE(strict.code, 0);
  EXPECT_NE(strict.err.find("non-manifold"), std::string::npos) << strict.err;
  EXPECT_NE(strict.err.find("--strict-manifold"), std::string::npos) << strict.err;
  EXPECT_GT(j["coverage"].get<double>(), 0.8);
  EXPECT_TRUE(fs::exists(Dir() / "neutral/report_heatmap.png"));
  EXPECT_TRUE(fs::exists(Dir() / "neutral/report_overlay.png"));  // the TU mesh over the scan
  // The reference surface: its control mesh and coefficients beside the TU mesh, its fit in the report.
  EXPECT_LT(j["reference"]["rms_mm"].get<double>(), 0.1) << j.dump(1);
  std::ifstream ref_in(Dir() / "neutral/reference.json");
  auto ref = nlohmann::json::parse(ref_in);
  EXPECT_EQ(ref["identity"].size(), 100u);
  EXPECT_EQ(ref["levels"].get<int>(), 2);
  // `recon eval` against the truth agrees with the error computed here, and --check enforces the bars.
  ASSERT_TRUE(WriteMesh(Dir() / "truth.ply", Mesh{s.base_mm, tu->F, {}, {}}).ok());
  r = Recon({"eval", "--tu", (Dir() / "neutral/tu.obj").string(), "--truth", (Dir() / "truth.ply").string(), "--check",
             "--out", (Dir() / "eval.json").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream ev_in(Dir() / "eval.json");
  auto ev = nlohmann::json::parse(ev_in);
  ASSERT_EQ(ev["expressions"].size(), 1u);
  EXPECT_NEAR(ev["expressions"][0]["face_mean_mm"].get<double>(), err, 1e-4);
  EXPECT_EQ(ev["expressions"][0]["landmark_mm"].size(), 68u);
  r = Recon({"eval", "--tu", (Dir() / "neutral/tu.obj").string(), "--truth", (Dir() / "truth.ply").string(), "--check",
             "--max-landmark-mm", "0.01"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("outside the bars"), std::string::npos) << r.err;
  r = Recon({"eval", "--tu", (Dir() / "scan.ply").string(), "--truth", (Dir() / "truth.ply").string()});
  EXPECT_EQ(r.code, 1);  // a scan is not a TU mesh: said, not compared
  EXPECT_NE(r.err.find("vertices"), std::string::npos) << r.err;
  // --scan scores the scan against the dense truth beside the truth mesh (hw_sim's truth/ folder):
  // without it, an error naming the file.
  r = Recon({"eval", "--tu", (Dir() / "neutral/tu.obj").string(), "--truth", (Dir() / "truth.ply").string(), "--scan",
             (Dir() / "scan.ply").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("mesh_dense.ply"), std::string::npos) << r.err;

  r = Recon({"dpmap", "--tu", (Dir() / "neutral/tu.obj").string(), "--scan", (Dir() / "scan.ply").string(),
             "--reference", (Dir() / "neutral/reference.obj").string(), "--size", "256", "--out",
             (Dir() / "neutral/dpmap").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("over the reference surface"), std::string::npos) << r.err;
  // A reference that is not this TU mesh's: a clear error naming it.
  Outcome bad = Recon({"dpmap", "--tu", (Dir() / "neutral/tu.obj").string(), "--scan", (Dir() / "scan.ply").string(),
                       "--reference", (Dir() / "scan.ply").string(), "--size", "64", "--out",
                       (Dir() / "neutral/bad").string()});
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("not its reference"), std::string::npos) << bad.err;
  auto map = ReadDisplacementMap(Dir() / "neutral/dpmap");
  ASSERT_TRUE(map.ok());
  EXPECT_TRUE(map->over_reference);
  EXPECT_GT(map->valid_fraction, 0.9);
  r = Recon({"rebuild", "--tu", (Dir() / "neutral/tu.obj").string(), "--dpmap", (Dir() / "neutral/dpmap").string(),
             "--levels", "1", "--out", (Dir() / "neutral/detailed.ply").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  auto det = ReadMesh(Dir() / "neutral/detailed.ply");
  ASSERT_TRUE(det.ok());
  EXPECT_EQ(det->F.rows(), tu->F.rows() * 64);
}

// Photos of the 30 frontal cameras + params.json -> `recon landmarks` (model from the ctest fixture
// landmark_model) -> `recon register` on those landmarks: the automatic path on files.
TEST(ReconCli, AutomaticLandmarksFromPhotos) {
  const auto& w = testing::World();
  auto cfg = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*cfg, false);
  sim::SceneOptions so{1};
  so.realism = sim::RealismOptions::InSpan();  // the CLI's plumbing, held to issue #4's in-span bars
  sim::Scene3d scene(w.model, sim::MakeSubject(53, 100, "", so.realism), nullptr, so);
  fs::path d = Dir() / "photos53";
  fs::create_directories(d / "images");
  std::vector<RigCamera> cams;
  sim::RenderOptions ro;
  for (const auto& c0 : sim::MakeRigCameras(rig, sim::RigTarget(w.model))) {
    if (c0.name[0] != 'F') continue;
    RigCamera c = c0.Scaled(1.0 / 16);
    cams.push_back(c);
    sim::Image8 img = scene.renderer().Render(c, ro);
    auto jpg = EncodeJpegRgb(img.rgb, img.width, img.height, 92);
    ASSERT_TRUE(jpg.ok());
    ASSERT_TRUE(AtomicWriteFile(d / "images" / ImageName(c), *jpg).ok());
  }
  ASSERT_TRUE(WriteParamsJson(d / "params.json", cams).ok());
  Mesh scan{scene.dense().positions, scene.dense().triangles, {}, {}};
  ASSERT_TRUE(WriteMesh(d / "scan.ply", scan).ok());
  const fs::path model = testing::LandmarkModelPath();
  Outcome r = Recon({"landmarks", "--photos", (d / "images").string(), "--calibration", (d / "params.json").string(),
                     "--model", model.string(), "--scan", (d / "scan.ply").string(), "--out", (d / "lm.json").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  auto lm = ReadLandmarks(d / "lm.json");
  ASSERT_TRUE(lm.ok()) << lm.error().ToString();
  double mean = 0;
  int n = 0;
  for (int l = 17; l < 68; ++l) {
    if (!lm->row(l).allFinite()) continue;
    mean += (lm->row(l) - scene.landmarks_mm().row(l)).norm();
    ++n;
  }
  mean /= std::max(n, 1);
  EXPECT_GE(n, 48);
  EXPECT_LT(mean, 2.0);
  std::ifstream rep_in(d / "lm_report.json");
  auto rep = nlohmann::json::parse(rep_in);
  EXPECT_GE(rep["photos_with_face"].size(), 12u) << rep.dump(1);
  r = Recon({"register", "--scan", (d / "scan.ply").string(), "--landmarks", (d / "lm.json").string(),
             "--landmark-source", "detected", "--nicp-vertex-level", "affine", "--out", (d / "neutral").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  auto tu = ReadMesh(d / "neutral/tu.obj");
  ASSERT_TRUE(tu.ok());
  double err = 0;
  for (int i = 0; i <= 9408; ++i) err += (tu->V.row(i) - scene.base_mm().row(i)).norm() / 9409;
  std::printf("recon landmarks: %d inner points, mean %.2f mm; registered TU face mean %.3f mm\n", n, mean, err);
  EXPECT_LT(err, 0.5);
  // Each triangulated point's confidence travels through the landmark file into the registration.
  auto set = ReadLandmarkSet(d / "lm.json");
  ASSERT_TRUE(set.ok());
  ASSERT_EQ(set->confidence.size(), 68);
  std::ifstream reg_in(d / "neutral/report.json");
  auto reg_rep = nlohmann::json::parse(reg_in);
  ASSERT_EQ(reg_rep["landmarks"]["confidence"].size(), 68u);
  EXPECT_EQ(reg_rep["stages"]["nicp_vertex_level"], "affine");  // --nicp-vertex-level reaches NICP
  for (int l = 17; l < 68; ++l) {
    if (!lm->row(l).allFinite()) continue;
    EXPECT_GT(set->confidence[l], 0) << l;
    EXPECT_LE(set->confidence[l], 1) << l;
    EXPECT_DOUBLE_EQ(reg_rep["landmarks"]["confidence"][l].get<double>(), set->confidence[l]) << l;
  }
  // Multi-view stereo of the same 30 photos. Without COLMAP: a clear error naming --colmap, nothing written.
  fs::remove(d / "mvs_scan.ply");  // from an earlier run in this build tree
  r = Recon({"mvs", "--photos", (d / "images").string(), "--calibration", (d / "params.json").string(), "--colmap",
             "/nonexistent/colmap", "--out", (d / "mvs_scan.ply").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--colmap"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d / "mvs_scan.ply"));
  // With Debian's colmap (single-scale patch match to keep the test short): the scan lies on the
  // subject's surface within half the frontal cameras' pixel footprint (0.78 mm here) at the median.
  r = Recon({"mvs", "--photos", (d / "images").string(), "--calibration", (d / "params.json").string(), "--pm-levels",
             "1", "--pm-iterations", "3", "--out", (d / "mvs_scan.ply").string()});
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fs::exists(d / "mvs_scan_mvs/mvs_report.json"));
  EXPECT_TRUE(fs::exists(d / "mvs_scan_mvs/stereo/depth_maps" / (ImageName(cams[0]) + ".geometric.bin")));
  {
    ReadOptions mm;
    mm.unit = LengthUnit::kMillimetre;
    auto ms = ReadMesh(d / "mvs_scan.ply", mm);
    ASSERT_TRUE(ms.ok()) << ms.error().ToString();
    ASSERT_GT(ms->V.rows(), 10000);
    SurfaceIndex truth(scene.dense().positions, scene.dense().triangles);
    std::vector<double> dist;
    for (int i = 0; i < ms->V.rows(); ++i) {
      auto p = truth.Closest(ms->V.row(i).transpose(), 50);
      dist.push_back(p.found ? p.distance : 50);
    }
    std::nth_element(dist.begin(), dist.begin() + long(dist.size() / 2), dist.end());
    std::printf("recon mvs: %ld scan vertices, median distance to the truth %.3f mm\n", long(ms->V.rows()),
                dist[dist.size() / 2]);
    EXPECT_LT(dist[dist.size() / 2], 0.39);
  }
  // A file that is not a model: a clear error naming it.
  { std::ofstream(d / "junk.dat") << "junk"; }
  r = Recon({"landmarks", "--photos", (d / "images").string(), "--calibration", (d / "params.json").string(),
             "--model", (d / "junk.dat").string(), "--out", (d / "lm2.json").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("junk.dat"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d / "lm2.json"));
  // No renders to train on.
  r = Recon({"train-landmarks", "--renders", d.string(), "--out", (d / "m.dat").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("truth/params.json"), std::string::npos) << r.err;
}

TEST(ReconCli, BadInputsFailClearly) {
  Outcome r = Recon({"register", "--scan", (Dir() / "nope.ply").string(), "--landmarks", "x.json", "--out",
                 (Dir() / "x").string()});
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("nope.ply"), std::string::npos) << r.err;
  { std::ofstream(Dir() / "garbage.ply") << "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n"; }
  { std::ofstream(Dir() / "lm68.json") << "{\"landmarks\": []}"; }
  r = Recon({"register", "--scan", (Dir() / "garbage.ply").string(), "--landmarks", (Dir() / "lm68.json").string(),
             "--out", (Dir() / "x").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("recon:"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(Dir() / "x/tu.obj"));  // nothing half-written
  r = Recon({"register", "--scan", (Dir() / "scan.ply").string(), "--landmarks", (Dir() / "lm68.json").string(),
             "--out", (Dir() / "x").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("expected 68"), std::string::npos) << r.err;
  // Cameras that cannot be the scan's (all behind the head) are refused, naming the way out.
  {
    std::vector<RigCamera> behind(3);
    for (int k = 0; k < 3; ++k) {
      RigCamera& c = behind[k];
      c.index = k;
      c.name = "F0" + std::to_string(k);
      c.serial = "90000" + std::to_string(k);
      c.model = "Canon EOS 5DS R";
      c.width = 868;
      c.height = 579;
      c.fx = c.fy = 2000;
      c.cx = 434;
      c.cy = 289.5;
      c.t = -(Eigen::Vector3d(100.0 * k, 0, -1000));  // R = I: looking along +z at the back of the head
    }
    ASSERT_TRUE(WriteParamsJson(Dir() / "behind.json", behind).ok());
  }
  r = Recon({"register", "--scan", (Dir() / "scan.ply").string(), "--landmarks", (Dir() / "lm.json").string(),
             "--calibration", (Dir() / "behind.json").string(), "--out", (Dir() / "x").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--observe-views 0"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(Dir() / "x/tu.obj"));
  r = Recon({"register", "--scan", (Dir() / "scan.ply").string(), "--landmarks", (Dir() / "lm.json").string(),
             "--expression", "smile", "--out", (Dir() / "x").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("neutral-tu"), std::string::npos) << r.err;
  // A session's calibration never falls back to the simulator's truth: by default the rig calibration
  // `recon calibrate` recorded before the session; none there is an error naming how to make one.
  {
    fs::path db = Dir() / "nocal.sqlite";
    fs::remove(db);
    auto st = session::Store::Open(db);
    ASSERT_TRUE(st.ok()) << st.error().ToString();
    session::SubjectInfo subj;
    subj.code = "NOCAL1";
    subj.consent_scope = "research";
    ASSERT_TRUE((*st)->AddSubject(subj).ok());
    ASSERT_TRUE((*st)->StartSession("NOCAL1", Dir() / "nocal_sessions", {"neutral"}).ok());
  }
  // Options are checked before the database is read: no landmark source named.
  r = Recon({"session", "--db", (Dir() / "nocal.sqlite").string(), "--scans-from-sim-truth", "--out",
             (Dir() / "s").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--landmark-model"), std::string::npos) << r.err;
  r = Recon({"session", "--db", (Dir() / "nocal.sqlite").string(), "--scans-from-sim-truth", "--oracle-landmarks",
             "--out", (Dir() / "s").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("rigctl calibrate-rig"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("recon calibrate"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--calibration params.json"), std::string::npos) << r.err;
  r = Recon({"session", "--db", (Dir() / "lm68.json").string(), "--scans-from-sim-truth", "--calibration",
             (Dir() / "lm68.json").string(), "--calibration-from-sim-truth", "--out", (Dir() / "s").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("exclude each other"), std::string::npos) << r.err;
  // recon calibrate on a database without target photos names rigctl calibrate-rig.
  r = Recon({"calibrate", "--db", (Dir() / "nocal.sqlite").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("rigctl calibrate-rig"), std::string::npos) << r.err;
  // ... and with --intrinsics board but none recorded, names how to make them (before it looks for target photos).
  r = Recon({"calibrate", "--db", (Dir() / "nocal.sqlite").string(), "--intrinsics", "board"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("rigctl calibrate-intrinsics"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("recon calibrate-intrinsics"), std::string::npos) << r.err;
  r = Recon({"calibrate", "--db", (Dir() / "nocal.sqlite").string(), "--intrinsics", "guess"});
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("--intrinsics"), std::string::npos) << r.err;
  // recon calibrate-intrinsics without board photos names rigctl calibrate-intrinsics.
  r = Recon({"calibrate-intrinsics", "--db", (Dir() / "nocal.sqlite").string()});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("rigctl calibrate-intrinsics"), std::string::npos) << r.err;
  r = Recon({"calibrate-intrinsics", "--db", (Dir() / "nocal.sqlite").string(), "--min-views", "2"});
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--min-views"), std::string::npos) << r.err;
  r = Recon({"calibrate-intrinsics", "--db", (Dir() / "nocal.sqlite").string(), "--board-shape", "round"});
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("--board-shape"), std::string::npos) << r.err;
  r = Recon({"frobnicate"});
  EXPECT_NE(r.code, 0);
}

}  // namespace
}  // namespace facerig::recon
