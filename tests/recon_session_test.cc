// `recon session` and `recon eval --session-out` end to end (issue #12 part 7): the sim rig captures
// a subject's neutral and one expression through the real capture path (rendered photos, truth
// beside them), the recon binary reconstructs the session from rigd's database, and eval reads the
// result back against the captures' truth. The scans and cameras come from the simulator through the
// two named ablations (the same as the demo: multi-view stereo and rig calibration are tested in
// mvs_scan_test and rig_calibration_test); the landmarks from the truth (--oracle-landmarks).
#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>

#include "recon/mesh/mesh.h"
#include "recon/template/template.h"
#include "tests/child_process.h"
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

json ReadJson(const fs::path& p) {
  auto t = ReadFile(p);
  EXPECT_TRUE(t.ok()) << p;
  return t.ok() ? json::parse(*t) : json();
}

TEST(ReconSession, ReconstructsTheSessionAndEvalReadsItBack) {
  testing::SimRig rig("recon_session", {{"sim", {{"images", "render"}}}, {"capture", {{"file_timeout_ms", 30000}}}});
  PreflightReport pre = rig.controller->Preflight();
  ASSERT_TRUE(pre.ok) << pre.ToJson().dump(2);
  rig.StartSubject("S0001");
  const std::vector<std::string> expressions = {"neutral", "smile"};
  std::map<std::string, fs::path> folder;
  for (const std::string& e : expressions) {
    auto rep = rig.controller->Capture(e, false);
    ASSERT_TRUE(rep.ok()) << e << ": " << rep.error().ToString();
    ASSERT_EQ(rep->status, CaptureStatus::kComplete) << rep->ToJson().dump(2);
  }
  auto session = rig.store->OpenSession();
  ASSERT_TRUE(session.ok() && session->has_value());
  auto caps = rig.store->CapturesOfSession((*session)->id);
  ASSERT_TRUE(caps.ok());
  for (const auto& c : *caps) folder[c.expression] = c.folder;
  ASSERT_EQ(folder.size(), 2u);

  const fs::path out = rig.dir / "recon", log = rig.dir / "recon.log";
  const std::string db = rig.config.storage.database.string();
  auto r = facerig::testing::RunChild(
      FACERIG_RECON_BIN,
      {"session", "--db", db, "--scans-from-sim-truth", "--calibration-from-sim-truth", "--oracle-landmarks",
       "--dpmap-size", "256", "--texture-size", "256", "--no-rig", "--out", out.string()},
      log);
  ASSERT_EQ(r.code, 0) << r.output;
  json sj = ReadJson(out / "session.json");
  ASSERT_EQ(sj["expressions"].size(), 2u) << sj.dump(1);
  EXPECT_EQ(sj["expressions"][0]["expression"], "neutral");  // neutral first: the expressions need its TU mesh
  for (const std::string& e : expressions) {
    const fs::path d = out / e;
    for (const char* f : {"tu.obj", "dpmap.png", "dpmap.json", "texture.png", "texture_gains.json", "report.json"}) {
      EXPECT_TRUE(fs::exists(d / f)) << d / f;
    }
    // Every body's photo got its own gain: the sim's bodies differ (hw_sim/rig/photometry.h).
    json g = ReadJson(d / "texture_gains.json");
    int estimated = 0;
    for (const auto& [name, c] : g["cameras"].items()) estimated += c["estimated"].get<bool>();
    EXPECT_GE(estimated, 40) << g.dump(1);
  }

  r = facerig::testing::RunChild(FACERIG_RECON_BIN, {"eval", "--session-out", out.string(), "--db", db}, log);
  ASSERT_EQ(r.code, 0) << r.output;
  json ev = ReadJson(out / "eval.json");
  ASSERT_EQ(ev["count"], 2);
  // eval's face mean is the mean vertex distance over the template's face region between the TU mesh
  // and the truth of the capture it came from: recomputed here from the files.
  recon::TemplateOptions to;
  to.expressions = false;
  to.identities = 0;
  auto tmpl = recon::LoadTemplate(to);
  ASSERT_TRUE(tmpl.ok());
  for (const auto& row : ev["expressions"]) {
    const std::string e = row["expression"];
    ASSERT_TRUE(folder.count(e)) << e;
    auto tu = recon::ReadMesh(out / e / "tu.obj", {});
    auto truth = recon::ReadMesh(folder[e] / "truth/mesh_base.obj", {});
    ASSERT_TRUE(tu.ok() && truth.ok());
    double sum = 0;
    for (int v : tmpl->face_vertices) sum += (tu->V.row(v) - truth->V.row(v)).norm();
    const double mean = sum / static_cast<double>(tmpl->face_vertices.size());
    EXPECT_NEAR(row["face_mean_mm"].get<double>(), mean, 1e-6) << e;
    EXPECT_EQ(row["landmark_mm"].size(), 68u);
    std::printf("%s: face mean %.3f mm, worst landmark %.2f mm\n", e.c_str(), mean,
                row["landmark_max_mm"].get<double>());
  }
  // Resuming (recon/session/stage_ledger.h). The same command again: every stage is skipped, nothing
  // is rewritten.
  const std::vector<std::string> args = {"session",
                                         "--db",
                                         db,
                                         "--scans-from-sim-truth",
                                         "--calibration-from-sim-truth",
                                         "--oracle-landmarks",
                                         "--dpmap-size",
                                         "256",
                                         "--texture-size",
                                         "256",
                                         "--no-rig",
                                         "--out",
                                         out.string()};
  const auto tu_time = fs::last_write_time(out / "neutral" / "tu.obj");
  r = facerig::testing::RunChild(FACERIG_RECON_BIN, args, log);
  ASSERT_EQ(r.code, 0) << r.output;
  sj = ReadJson(out / "session.json");
  EXPECT_EQ(sj["stages_run"], 0) << sj.dump(1);
  EXPECT_EQ(sj["stages_skipped"], 6) << sj.dump(1);  // register, dpmap, texture of two expressions
  EXPECT_EQ(fs::last_write_time(out / "neutral" / "tu.obj"), tu_time);
  auto stages_of = [&](const json& j, const std::string& e) {
    std::map<std::string, json> m;
    for (const auto& row : j["expressions"])
      if (row["expression"] == e)
        for (const auto& st : row["stages"]) m[st["stage"].get<std::string>()] = st;
    return m;
  };
  // A damaged output: its stage runs again (and only the stages whose inputs it changes after it).
  {
    std::ofstream f(out / "smile" / "tu.obj", std::ios::app);
    f << "# damaged\n";
  }
  r = facerig::testing::RunChild(FACERIG_RECON_BIN, args, log);
  ASSERT_EQ(r.code, 0) << r.output;
  sj = ReadJson(out / "session.json");
  auto smile = stages_of(sj, "smile"), neutral = stages_of(sj, "neutral");
  EXPECT_FALSE(smile["register"]["skipped"].get<bool>());
  EXPECT_EQ(smile["register"]["why"], "tu.obj changed");
  for (const char* st : {"register", "dpmap", "texture"}) EXPECT_TRUE(neutral[st]["skipped"].get<bool>()) << st;
  EXPECT_EQ(recon::ReadMesh(out / "smile" / "tu.obj", {})->V.rows(), tmpl->num_vertices());
  // An option of one stage: that stage runs again, for every expression, and says why.
  std::vector<std::string> smaller = args;
  smaller[std::find(smaller.begin(), smaller.end(), "--dpmap-size") - smaller.begin() + 1] = "128";
  r = facerig::testing::RunChild(FACERIG_RECON_BIN, smaller, log);
  ASSERT_EQ(r.code, 0) << r.output;
  sj = ReadJson(out / "session.json");
  EXPECT_EQ(sj["stages_run"], 2) << sj.dump(1);
  for (const std::string& e : expressions) {
    auto st = stages_of(sj, e);
    EXPECT_EQ(st["dpmap"]["why"], "inputs changed: size") << e;
    EXPECT_TRUE(st["register"]["skipped"].get<bool>() && st["texture"]["skipped"].get<bool>()) << e;
    EXPECT_EQ(ReadJson(out / e / "dpmap.json")["size"], 128) << e;
  }
  // --no-resume runs everything.
  smaller.push_back("--no-resume");
  r = facerig::testing::RunChild(FACERIG_RECON_BIN, smaller, log);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(ReadJson(out / "session.json")["stages_run"], 6);

  // A session folder that is not one is refused with the option named.
  r = facerig::testing::RunChild(FACERIG_RECON_BIN, {"eval", "--session-out", rig.dir.string(), "--db", db}, log);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find("session"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace facerig::rigd
