// Issue #14 end to end below registration: simulated subjects' 20 TU meshes (hw_sim's true base
// meshes: what a perfect registration gives; registration has its own tests) -> `recon rig` ->
// `recon model update` one subject at a time -> the model versions, a rebuild that must agree with
// them, and the representation power on held-out subjects outside the model. Figures and the
// cumulative error plot go to build/test-tmp/bilinear_model/.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "common/protocol/expression_protocol.h"
#include "recon/app/model_commands.h"
#include "recon/bilinear/model_store.h"
#include "recon/bilinear/representation.h"
#include "recon/export/npz.h"
#include "recon/mesh/mesh.h"
#include "recon/rig/rig_io.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

fs::path Work() {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / "bilinear_model";
  fs::create_directories(d);
  return d;
}

// The fake sessions' neutral texture maps: texels per side, and each texel's albedo seen over its
// own footprint (hw_sim's ~250 mm of skin per unit of UV: 0.5 mm).
constexpr int kTextureSize = 512;
double TexelMm(const testing::TrueAlbedo& a) { return a.mm_per_uv() / kTextureSize; }

// A `recon session --out` folder for subject `seed` holding its TU meshes (all 20, or `skip` left out)
// and, with `texture`, the neutral's texture map: the subject's true albedo (what a perfect texture
// stage gives under even white light).
fs::path FakeSessionOut(uint64_t seed, const std::string& skip = "", bool texture = false) {
  const Template& t = testing::SharedTemplate();
  fs::path out = Work() / fmt::format("session_{}", seed);
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& name : FaceScapeProtocol()) {
    if (name == skip) continue;
    Mesh m = t.mesh;
    m.V = testing::MakeSimScan(seed, name, 1).base_mm;
    EXPECT_TRUE(WriteMesh(out / name / "tu.obj", m).ok());
    rows.push_back({{"expression", name}, {"folder", (out / name).string()}});
  }
  if (texture) {
    const testing::TrueAlbedo albedo(seed);
    auto png = EncodePngRgb8(albedo.Texture(kTextureSize, TexelMm(albedo)), kTextureSize, kTextureSize);
    EXPECT_TRUE(png.ok() && AtomicWriteFile(out / "neutral" / "texture.png", *png).ok());
  }
  nlohmann::json j{{"subject", fmt::format("SIM{}", seed)}, {"expressions", rows}};
  EXPECT_TRUE(AtomicWriteFile(out / "session.json", j.dump(1)).ok());
  return out;
}

std::vector<int> FaceMask() { return testing::SharedTemplate().face_vertices; }

TEST(BilinearModel, RigsUpdateTheModelAndHeldOutSubjectsAreFitted) {
  const fs::path model_dir = Work() / "model";
  fs::remove_all(model_dir);
  const int kSubjects = 8;
  std::vector<fs::path> rigs;
  ModelArgs up;
  up.action = ModelAction::kUpdate;
  up.model_dir = model_dir;
  up.model.identity_rank = 50;  // clipped to the subject count
  for (int n = 0; n < kSubjects; ++n) {
    RigArgs ra;
    ra.session_out = FakeSessionOut(1500 + n, "", n != kSubjects - 1);  // the last one has no texture
    ra.write_obj = n == 0;
    auto rig = RunRig(ra);
    ASSERT_TRUE(rig.ok()) << rig.error().ToString();
    rigs.push_back(*rig);
    up.rigs = {*rig};
    ASSERT_TRUE(RunModel(up).ok());
  }
  EXPECT_TRUE(fs::exists(Work() / "session_1500/rig/shapes/01_browDown_L.obj"));
  auto store = ModelStore::Open(model_dir);
  ASSERT_TRUE(store.ok());
  auto versions = store->Versions();
  ASSERT_TRUE(versions.ok());
  ASSERT_EQ(versions->size(), static_cast<size_t>(kSubjects));  // one version per subject
  EXPECT_EQ(versions->back().subjects.size(), static_cast<size_t>(kSubjects));
  EXPECT_EQ(versions->back().subjects[3], "SIM1503");
  // A rebuild from the same rigs agrees with the chain of updates (bilinear_test states the bounds).
  ModelArgs rb = up;
  rb.action = ModelAction::kRebuild;
  rb.rigs.clear();
  ASSERT_TRUE(RunModel(rb).ok());
  auto cur = store->Current();
  ASSERT_TRUE(cur.ok() && *cur);
  EXPECT_EQ((*cur)->kind, "rebuild");
  auto rebuilt = store->Load(**cur);
  auto updated = store->Load((*versions)[kSubjects - 1]);
  ASSERT_TRUE(rebuilt.ok() && updated.ok());
  EXPECT_LT((rebuilt->identity - updated->identity).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((rebuilt->core - updated->core).cwiseAbs().maxCoeff(), 1e-3f);  // mm, float32 core of ~100 mm values
  // Every subject is reproduced by its own identity weights (K = N: exact up to float32).
  for (int n = 0; n < kSubjects; n += 3) {
    RigResult r;
    ASSERT_TRUE(ReadRigFile(rigs[n], &r).ok());
    for (int e : {0, 27, 46}) {
      const Eigen::MatrixXd B = rebuilt->Shape(rebuilt->identity.row(n).transpose(), e);
      EXPECT_LT((B - r.Shape(e)).cwiseAbs().maxCoeff(), 1e-3) << n << " " << e;
    }
  }

  // The colour part: every subject with a texture, each reproduced by its own coefficients
  // (K = Nc - 1); against the truth, the albedo at each face vertex's UV. The rig's colour is the
  // bilinear interpolation of 8-bit texels, so it differs from the albedo at the vertex by the
  // rounding (<= 0.5) plus the field's variation within a texel (0.5 mm: the multi-scale noise and
  // freckles are mm-scale and smooth there; pores and follicles at the texel footprint are faded).
  const ColourModel& cm = rebuilt->colour;
  ASSERT_EQ(cm.subjects, (std::vector<int>{0, 1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(cm.rank(), kSubjects - 2);
  {  // `recon model info` shows it per version (the first version: one colour subject, no component)
    auto info = ModelInfo(model_dir);
    ASSERT_TRUE(info.ok()) << info.error().ToString();
    ASSERT_EQ(info->size(), static_cast<size_t>(kSubjects + 1));
    EXPECT_EQ((*info)[0]["colour_subjects"], 1);
    EXPECT_EQ((*info)[0]["colour_rank"], 0);
    EXPECT_EQ(info->back()["colour_subjects"], kSubjects - 1);
    EXPECT_EQ(info->back()["colour_rank"], kSubjects - 2);
  }
  {
    const Template& t = testing::SharedTemplate();
    const std::vector<int> uv_of = FirstCornerUvs(t.mesh);
    double worst_mean = 0, worst_own = 0;
    for (int j = 0; j < static_cast<int>(cm.subjects.size()); j += 3) {
      const testing::TrueAlbedo albedo(1500 + cm.subjects[j]);
      const Eigen::VectorXd x = cm.Evaluate(cm.weights.row(j).transpose());
      RigResult r;
      ASSERT_TRUE(ReadRigFile(rigs[cm.subjects[j]], &r).ok());
      double sum = 0, own = 0;
      int count = 0;
      for (int v : FaceMask()) {
        ASSERT_TRUE(r.colour_valid[v]) << v;  // a full texture: every face vertex coloured
        const Eigen::Vector3d truth = albedo.Srgb(t.mesh.UV(uv_of[v], 0), t.mesh.UV(uv_of[v], 1), TexelMm(albedo));
        for (int c = 0; c < 3; ++c) {
          sum += std::abs(x[3 * v + c] - truth[c]);
          own = std::max(own, std::abs(x[3 * v + c] - r.colour_rgb(v, c)));
          ++count;
        }
      }
      worst_mean = std::max(worst_mean, sum / count);
      worst_own = std::max(worst_own, own);
    }
    std::printf(
        "colour model: %d subjects, %d components; face vertices vs the true albedo: worst mean %.3f of 255; "
        "own colours reproduced within %.2g\n",
        static_cast<int>(cm.subjects.size()), cm.rank(), worst_mean, worst_own);
    EXPECT_LT(worst_own, 1e-2);
    EXPECT_LT(worst_mean, 1.5);
  }

  // FaceScape's .npz and TU layout; facescape_npz_check.py (numpy) reproduces these references.
  {
    ExportArgs ex;
    ex.model_dir = model_dir;
    ex.session_outs = {Work() / "session_1500"};
    ex.out = Work() / "export";
    ASSERT_TRUE(RunExport(ex).ok());
    EXPECT_TRUE(fs::exists(ex.out / "1/models_reg/2_smile.obj"));
    auto info = nlohmann::json::parse(*ReadFile(ex.out / "facescape_bm_info.json"));
    EXPECT_EQ(info["identities"].size(), static_cast<size_t>(kSubjects));
    EXPECT_FALSE(info["identities"][0].contains("age"));  // personal fields only when asked
    std::vector<int32_t> ns, es;
    std::vector<double> verts;
    for (int n : {0, 4}) {
      RigResult r;
      ASSERT_TRUE(ReadRigFile(rigs[n], &r).ok());
      for (int e : {0, 27, 46}) {
        ns.push_back(n);
        es.push_back(e);
        const Eigen::MatrixXd B = r.Shape(e);
        for (int v = 0; v < B.rows(); ++v) {
          for (int c = 0; c < 3; ++c) verts.push_back(B(v, c));
        }
      }
    }
    // The reference archive in ZIP64 form, so that numpy reading it checks the ZIP64 records a
    // full-scale model (core over 4 GiB) gets.
    NpzWriter ref;
    ref.ForceZip64(true);
    ref.AddI32("n", {static_cast<int64_t>(ns.size())}, ns);
    ref.AddI32("e", {static_cast<int64_t>(es.size())}, es);
    ref.AddF64("verts", {static_cast<int64_t>(ns.size()), testing::SharedTemplate().num_vertices(), 3}, verts);
    // Colour references: colour subjects 0 and 5's own colours (RGB) where their textures had them.
    std::vector<int32_t> cj, cvalid;
    std::vector<double> colours;
    for (int j : {0, 5}) {
      RigResult r;
      ASSERT_TRUE(ReadRigFile(rigs[cm.subjects[j]], &r).ok());
      cj.push_back(j);
      for (int v = 0; v < r.colour_rgb.rows(); ++v) {
        cvalid.push_back(r.colour_valid[v]);
        for (int c = 0; c < 3; ++c) colours.push_back(r.colour_rgb(v, c));
      }
    }
    const int64_t nv = testing::SharedTemplate().num_vertices();
    ref.AddI32("colour_j", {static_cast<int64_t>(cj.size())}, cj);
    ref.AddI32("colour_valid", {static_cast<int64_t>(cj.size()), nv}, cvalid);
    ref.AddF64("colours_rgb", {static_cast<int64_t>(cj.size()), nv, 3}, colours);
    ASSERT_TRUE(ref.Write(ex.out / "reference.npz").ok());
  }

  // Bad inputs leave the current version as it was and say what to do.
  const int before = (*cur)->version;
  up.rigs = {rigs[2]};
  auto dup = RunModel(up);
  ASSERT_FALSE(dup.ok());
  EXPECT_NE(dup.error().ToString().find("rebuild"), std::string::npos) << dup.error().ToString();
  RigArgs missing;
  missing.session_out = FakeSessionOut(1599, "grin");
  auto mr = RunRig(missing);
  ASSERT_FALSE(mr.ok());
  EXPECT_NE(mr.error().ToString().find("--allow-missing"), std::string::npos) << mr.error().ToString();
  missing.allow_missing = true;
  missing.write_obj = false;
  auto partial = RunRig(missing);
  ASSERT_TRUE(partial.ok()) << partial.error().ToString();
  RigFileInfo pinfo = *ReadRigFile(*partial, nullptr);
  EXPECT_EQ(pinfo.expressions.size(), 18u);
  {  // a damaged current model file: the update is refused, nothing is added
    const fs::path f = (*cur)->file;
    std::string data = *ReadFile(f);
    ASSERT_TRUE(AtomicWriteFile(Work() / "model_backup.frbm", data).ok());
    data[data.size() - 10] ^= 1;
    ASSERT_TRUE(AtomicWriteFile(f, data).ok());
    up.rigs = {*partial};
    auto bad = RunModel(up);
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.error().code, ErrorCode::kCorrupt) << bad.error().ToString();
    ASSERT_TRUE(AtomicWriteFile(f, *ReadFile(Work() / "model_backup.frbm")).ok());
  }
  auto after = store->Current();
  ASSERT_TRUE(after.ok() && *after);
  EXPECT_EQ((*after)->version, before);

  // Representation power on held-out subjects (not in the model), neutral and two expressions.
  std::vector<Eigen::MatrixXd> held_out;
  for (uint64_t seed : {1590u, 1591u}) {
    for (const char* e : {"neutral", "smile", "jaw_left"}) held_out.push_back(testing::MakeSimScan(seed, e, 1).base_mm);
  }
  std::vector<int> ranks{1, 2, 4, kSubjects};
  auto curve = RepresentationPower(*rebuilt, held_out, ranks, FaceMask());
  ASSERT_TRUE(curve.ok()) << curve.error().ToString();
  std::fprintf(stderr, "held-out fit (%zu meshes of 2 subjects outside the %d-subject model), face vertices:\n",
               held_out.size(), kSubjects);
  for (const auto& row : *curve) {
    std::fprintf(stderr, "  %2d identity params: mean %.3f median %.3f p90 %.3f mm, within 1 mm %.1f %%\n", row.rank,
                 row.mean_mm, row.median_mm, row.p90_mm, 100 * row.FractionWithin(1.0));
  }
  for (size_t r = 1; r < curve->size(); ++r) EXPECT_LE((*curve)[r].mean_mm, (*curve)[r - 1].mean_mm + 1e-6);
  EXPECT_LT(curve->back().mean_mm, curve->front().mean_mm);
  ASSERT_TRUE(WriteCurvePng(Work() / "representation.png", *curve).ok());
  // The same fit through `recon model fit`.
  Mesh m = testing::SharedTemplate().mesh;
  m.V = held_out[1];
  ASSERT_TRUE(WriteMesh(Work() / "held_out_smile.obj", m).ok());
  ModelArgs fit;
  fit.action = ModelAction::kFit;
  fit.model_dir = model_dir;
  fit.tu = Work() / "held_out_smile.obj";
  fit.out = Work() / "fit_smile.json";
  ASSERT_TRUE(RunModel(fit).ok());
  auto fj = nlohmann::json::parse(*ReadFile(fit.out));
  EXPECT_NEAR(fj["face_mean_mm"].get<double>(), (*curve).back().mean_mm, 1.0);
  EXPECT_TRUE(fj["expression_weights"].contains("mouthSmile_L")) << fj.dump();
}

}  // namespace
}  // namespace facerig::recon
