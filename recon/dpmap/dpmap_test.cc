#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

#include "recon/dpmap/displacement.h"
#include "recon/dpmap/dpmap_io.h"
#include "recon/dpmap/rebuild.h"
#include "recon/geom/surface_index.h"
#include "recon/register/reference_surface.h"
#include "recon/register/register.h"
#include "recon/scan/degrade.h"
#include "recon/scan/despike.h"
#include "recon/testing/sim_scan.h"
#include "recon/uvmap/uv_raster.h"

namespace facerig::recon {
namespace {

// The tests on registered meshes use hw_sim's in-span subjects (sim::RealismOptions::InSpan()): the
// reference surface can then follow the true base exactly and these figures measure the map's own
// extraction. On out-of-model subjects (the simulator's default) the map does not hold yet: smile /
// brow_raiser of seed 31 correlate 0.07 / 0.07 with the true detail (rebuild MAE 0.19 mm), issue #12's
// note. ExtractionOnTheTrueTuMesh and the file tests run on the default (out-of-model) subjects.
testing::SimScan InSpanScan(uint64_t seed, const std::string& expression, int levels) {
  return testing::MakeSimScan(seed, expression, levels, 0, sim::RealismOptions::InSpan());
}
namespace fs = std::filesystem;

const Template& Tmpl() {
  static Template* t = [] {
    auto r = LoadTemplate();
    if (!r.ok()) throw std::runtime_error(r.error().ToString());
    return new Template(std::move(*r));
  }();
  return *t;
}

fs::path Dir() {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp/recon_dpmap";
  fs::create_directories(d);
  return d;
}

bool FaceTriangle(int f) {
  const auto& F = Tmpl().mesh.F;
  return Tmpl().InFace(F(f, 0)) && Tmpl().InFace(F(f, 1)) && Tmpl().InFace(F(f, 2));
}

// Registers `s` (neutral, or through the subject's neutral for an expression) on `scan` and fits its
// reference surface (the expression's through the neutral's, as `recon session` does).
struct Registered {
  Mesh tu;
  ReferenceSurface reference;
};
// Dev (FACERIG_DPMAP_DEV_FIELD=rms,expression_rms): the shape-model stage's normal field
// (RegisterOptions::model_field_rms_mm, expression_field_rms_mm; 0 = off).
RegisterOptions DevRegisterOptions() {
  RegisterOptions o;
  if (const char* f = std::getenv("FACERIG_DPMAP_DEV_FIELD")) {
    std::stringstream ss(f);
    std::string tok;
    if (std::getline(ss, tok, ',')) o.model_field_rms_mm = std::strtod(tok.c_str(), nullptr);
    if (std::getline(ss, tok, ',')) o.expression_field_rms_mm = std::strtod(tok.c_str(), nullptr);
  }
  return o;
}

Registered RegisterTu(uint64_t seed, const testing::SimScan& s, const Mesh& scan, const ReferenceOptions& ro = {},
                      const sim::RealismOptions& realism = sim::RealismOptions::InSpan()) {
  // The neutral at the expressions' density (2 Loop levels, as every expression here), as the rig
  // captures both: an expression's reference is fitted over the neutral's surface, and a coarser
  // neutral carries its facets into it (in-span smile / brow_raiser of seed 31 0.90 / 0.85 over a
  // 1-level neutral). FACERIG_DPMAP_DEV_NEUTRAL_LEVELS (dev) sets another.
  const int neutral_levels =
      std::getenv("FACERIG_DPMAP_DEV_NEUTRAL_LEVELS") ? std::atoi(std::getenv("FACERIG_DPMAP_DEV_NEUTRAL_LEVELS")) : 2;
  auto neutral = s.expression == "neutral" ? s : testing::MakeSimScan(seed, "neutral", neutral_levels, 0, realism);
  SurfaceIndex ni(neutral.scan.V, neutral.scan.F);
  const RegisterOptions rgo = DevRegisterOptions();
  auto rn = RegisterScan(Tmpl(), ni, neutral.landmarks_mm, rgo);
  EXPECT_TRUE(rn.ok()) << rn.error().ToString();
  SurfaceIndex si(scan.V, scan.F);
  if (s.expression == "neutral") {
    Mesh tu = &scan == &s.scan ? rn->tu : RegisterScan(Tmpl(), si, s.landmarks_mm, rgo)->tu;
    auto ref = FitReferenceSurface(Tmpl(), si, tu, nullptr, nullptr, ro);
    EXPECT_TRUE(ref.ok()) << ref.error().ToString();
    return {tu, *ref};
  }
  auto nref = FitReferenceSurface(Tmpl(), ni, rn->tu, nullptr, nullptr, ro);
  EXPECT_TRUE(nref.ok());
  const auto* def = sim::FindExpression(testing::World().expressions, s.expression);
  auto start = MakeExpressionStart(Tmpl(), rn->tu.V, def->weights);
  EXPECT_TRUE(start.ok());
  auto r = RegisterScan(Tmpl(), si, s.landmarks_mm, rgo, &*start);
  EXPECT_TRUE(r.ok()) << r.error().ToString();
  auto ref = FitReferenceSurface(Tmpl(), si, r->tu, &def->weights, &*nref, ro);
  EXPECT_TRUE(ref.ok()) << ref.error().ToString();
  return {r->tu, *ref};
}

// The scan as `recon` loads it: spikes removed (scan/despike.h).
Mesh Despiked(const Mesh& raw) {
  auto r = RemoveSpikes(raw);
  if (!r.ok()) {
    ADD_FAILURE() << r.error().ToString();
    return raw;
  }
  return std::move(r->mesh);
}

struct DetailScore {
  double rebuild_mae_mm = 0;  // base + displacement vs the raw scan, face region
  double correlation = 0;     // displacement vs the true detail at the same surface point
  double valid = 0;
  double truth_sd_mm = 0;                                 // sd of the true detail over the scored texels
  double err_p50_mm = 0, err_p90_mm = 0, err_p99_mm = 0;  // |map - true detail| percentiles
  double map_sd_mm = 0;                                   // sd of the map over the scored texels
  double narrow_correlation = 0;  // the same correlation over the narrow face only (Region::kNarrowFace:
                                  // no ears, jaw line or forehead edge)
};

// Pearson correlation of a and b over the entries with keep[i] (all when keep is empty); also their sds.
struct Correlated {
  double r = 0, sd_a = 0, sd_b = 0;
};
Correlated Correlation(const std::vector<double>& a, const std::vector<double>& b, const std::vector<char>& keep = {}) {
  double ma = 0, mb = 0;
  int n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!keep.empty() && !keep[i]) continue;
    ma += a[i];
    mb += b[i];
    ++n;
  }
  if (n < 2) return {};
  ma /= n;
  mb /= n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!keep.empty() && !keep[i]) continue;
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return {sab / std::sqrt(saa * sbb), std::sqrt(saa / n), std::sqrt(sbb / n)};
}

DetailScore Score(const Mesh& tu, const DisplacementMap& map, const testing::SimScan& s, const Mesh& raw) {
  DetailScore sc;
  sc.valid = map.valid_fraction;
  // 1. Rebuild at the raw scan's density and measure against the raw scan.
  const int levels = 0;  // B (2 Loop levels) already matches the scan's density
  auto detailed = RebuildDetailed(tu, map, levels);
  EXPECT_TRUE(detailed.ok());
  SurfaceIndex raw_index(raw.V, raw.F);
  std::vector<char> face_vertex(detailed->V.rows(), 0);
  for (int f = 0; f < detailed->F.rows(); ++f) {
    if (FaceTriangle(f >> (2 * (levels + map.base_levels)))) {
      for (int k = 0; k < 3; ++k) face_vertex[detailed->F(f, k)] = 1;
    }
  }
  double sum = 0;
  int count = 0;
  for (int i = 0; i < detailed->V.rows(); ++i) {
    if (!face_vertex[i]) continue;
    SurfacePoint p = raw_index.Closest(detailed->V.row(i).transpose(), 5);
    if (!p.found || p.on_boundary) continue;  // holes: nothing to compare with
    sum += p.distance;
    ++count;
  }
  sc.rebuild_mae_mm = sum / count;
  // 2. Correlation with the true displacement at the same surface point (the dense truth mesh).
  SurfaceIndex truth(s.scan.V, s.scan.F);
  Mesh B = BaseSurface(tu, map.base_levels);
  UvRaster r = RasterizeUv(B, map.size);
  Eigen::MatrixXd N = VertexNormals(B.V, B.F);
  std::vector<double> a, b;
  std::vector<int> texel;
  std::vector<char> in_narrow;
  const bool dev_narrow = std::getenv("FACERIG_DPMAP_DEV_NARROW") != nullptr;
  const bool dev_at_hit = std::getenv("FACERIG_DPMAP_DEV_AT_HIT") != nullptr;
  for (size_t i = 0; i < r.tri.size(); ++i) {
    if (r.tri[i] < 0 || !map.valid[i] || map.filled[i] || !FaceTriangle(r.tri[i] >> (2 * map.base_levels))) continue;
    const int f0 = r.tri[i] >> (2 * map.base_levels);
    bool narrow = true;
    for (int k = 0; k < 3; ++k) narrow = narrow && Tmpl().region[Tmpl().mesh.F(f0, k)] == Region::kNarrowFace;
    if (!narrow && dev_narrow) continue;  // dev: everything on the narrow face only
    Eigen::Vector3d q = r.Position(static_cast<int>(i), B.V, B.F) + map.mm[i] * r.Normal(static_cast<int>(i), N, B.F);
    SurfacePoint p = truth.Closest(q, 2);
    if (!p.found) continue;
    double g = 0;
    for (int k = 0; k < 3; ++k) g += p.bary[k] * s.dense.displacement_mm[s.scan.F(p.triangle, k)];
    if (dev_at_hit) {
      // Dev: the truth at the map's own measurement (the first hit along B's normal, as the map casts).
      const Eigen::Vector3d p0 = r.Position(static_cast<int>(i), B.V, B.F), n0 = r.Normal(static_cast<int>(i), N, B.F);
      SurfacePoint hp = truth.Ray(p0 - 3.0 * n0, n0, 0, 6.0);
      if (!hp.found) continue;
      g = 0;
      for (int k = 0; k < 3; ++k) g += hp.bary[k] * s.dense.displacement_mm[s.scan.F(hp.triangle, k)];
    }
    a.push_back(map.mm[i]);
    b.push_back(g);
    texel.push_back(static_cast<int>(i));
    in_narrow.push_back(narrow);
  }
  if (std::getenv("FACERIG_DPMAP_DEV_TAIL")) {
    // Dev: how much of the map's variance is in its worst texels.
    std::vector<double> e(a.size());
    for (size_t k = 0; k < a.size(); ++k) e[k] = std::abs(a[k] - b[k]);
    std::vector<double> sorted = e;
    std::sort(sorted.begin(), sorted.end());
    for (double q : {0.999, 0.995, 0.99}) {
      const double cut = sorted[static_cast<size_t>(q * (sorted.size() - 1))];
      std::vector<char> kept(a.size());
      for (size_t k = 0; k < a.size(); ++k) kept[k] = e[k] <= cut;
      const Correlated c = Correlation(a, b, kept);
      int side = 0, worst = 0;
      for (size_t k = 0; k < a.size(); ++k)
        if (e[k] > cut) {
          ++worst;
          const int x = texel[k] % map.size;
          if (x < map.size * 12 / 100 || x > map.size * 88 / 100) ++side;
        }
      std::printf(
          "    worst %.1f%% (|error| > %.4f mm, max %.3f; %d of %d at the sides, ears) left out: correlation "
          "%.3f, map sd %.4f\n",
          100 * (1 - q), cut, sorted.back(), side, worst, c.r, c.sd_a);
    }
  }
  if (std::getenv("FACERIG_DPMAP_DEV_CUT")) {
    // Dev: the map's texels with |map| above a cut declared unmeasured: how many, and the correlation left.
    double tmax = 0;
    for (double g : b) tmax = std::max(tmax, std::abs(g));
    for (double cut : {0.05, 0.1, 0.2, 0.3, 0.5}) {
      std::vector<char> kept(a.size());
      int out = 0, out_truth = 0;
      for (size_t k = 0; k < a.size(); ++k) {
        kept[k] = std::abs(a[k]) <= cut;
        out += !kept[k];
        out_truth += std::abs(b[k]) > cut;
      }
      std::printf(
          "    |map| > %.2f mm cut: %.3f%% of texels (truth over it: %.3f%%, truth max %.3f); correlation %.3f\n", cut,
          100.0 * out / a.size(), 100.0 * out_truth / a.size(), tmax, Correlation(a, b, kept).r);
    }
  }
  if (const char* path = std::getenv("FACERIG_DPMAP_DEV_ERROR_IMAGE")) {
    // Dev: |map - truth| per texel as an 8-bit PGM, 0..0.05 mm (white = 0.05 mm or more).
    std::vector<unsigned char> img(static_cast<size_t>(map.size) * map.size, 0);
    for (size_t k = 0; k < a.size(); ++k)
      img[texel[k]] = static_cast<unsigned char>(std::min(255.0, std::abs(a[k] - b[k]) / 0.05 * 255.0));
    std::FILE* f = std::fopen(path, "wb");
    if (f) {
      std::fprintf(f, "P5\n%d %d\n255\n", map.size, map.size);
      std::fwrite(img.data(), 1, img.size(), f);
      std::fclose(f);
    }
  }
  const Correlated all = Correlation(a, b);
  sc.correlation = all.r;
  sc.narrow_correlation = Correlation(a, b, in_narrow).r;
  sc.truth_sd_mm = all.sd_b;
  sc.map_sd_mm = all.sd_a;
  std::vector<double> err(a.size());
  for (size_t i = 0; i < a.size(); ++i) err[i] = std::abs(a[i] - b[i]);
  std::sort(err.begin(), err.end());
  if (!err.empty()) {
    sc.err_p50_mm = err[err.size() / 2];
    sc.err_p90_mm = err[err.size() * 9 / 10];
    sc.err_p99_mm = err[err.size() * 99 / 100];
  }
  return sc;
}

// Detail of two expressions with wrinkles, on registered TU meshes: the bars, rebuild within
// 0.15 mm of the raw scan and correlation with the true detail field >= 0.9 (measured 0.95 / 0.93,
// smile / brow_raiser; issue #4's note). Heights over the TU mesh itself (no reference) correlate far
// less: its vertex-scale normal noise.
TEST(Dpmap, ExpressionDetailOnRegisteredMeshes) {
  for (const char* expr : {"smile", "brow_raiser"}) {
    auto s = InSpanScan(31, expr, 2);
    Registered reg = RegisterTu(31, s, s.scan);
    const SurfaceIndex index(s.scan.V, s.scan.F);
    DpmapOptions o;
    o.size = 1024;
    auto map = ComputeDisplacement(reg.tu, index, o, &reg.reference.control);
    ASSERT_TRUE(map.ok()) << map.error().ToString();
    DetailScore sc = Score(reg.tu, *map, s, s.scan);
    auto tu_only = ComputeDisplacement(reg.tu, index, o);
    ASSERT_TRUE(tu_only.ok());
    const double tu_corr = Score(reg.tu, *tu_only, s, s.scan).correlation;
    std::printf("%s: valid %.3f, base-smooth gap %.3f mm, rebuild MAE %.4f mm, correlation %.3f (TU only %.3f), "
                "range [%.3f, %.3f], reference rms %.4f mm\n",
                expr, sc.valid, map->gap_mean_mm, sc.rebuild_mae_mm, sc.correlation, tu_corr, map->min_mm,
                map->max_mm, reg.reference.rms_mm);
    EXPECT_LE(sc.rebuild_mae_mm, 0.15) << expr;
    EXPECT_GE(sc.correlation, 0.9) << expr;
    EXPECT_LT(tu_corr, sc.correlation - 0.2) << expr;
    EXPECT_GT(sc.valid, 0.95) << expr;
    EXPECT_GE(map->min_mm, -o.max_detail_mm);
    EXPECT_LE(map->max_mm, o.max_detail_mm);
  }
}

// A neutral's reference follows the scan where the shape model cannot (ReferenceOptions::field_rms_mm,
// the normal field, and follow_scale_mm, 4 mm), compared with the modes alone: on an in-span neutral
// the map then meets issue #4's correlation bar (the modes alone left their broad mismatch, 0.01 mm
// rms, in a map whose pores are 0.007 mm sd); on an out-of-model neutral (seed 36: not used by another
// test) the modes alone leave 0.5 mm rms of the face's own shape in the map, and with the field and
// the follow stage the map rebuilds the scan within issue #4's 0.15 mm. Its correlation with the true
// detail stays low there (0.24, narrow face 0.46: printed; issue #12's note): the error is at the
// ears, lids, alae and lip corners, where the skin folds, against 0.007 mm of pores.
TEST(Dpmap, NeutralReferenceFollowsTheScan) {
  for (bool in_span : {true, false}) {
    const uint64_t seed = in_span ? 31 : 36;
    const sim::RealismOptions realism = in_span ? sim::RealismOptions::InSpan() : sim::RealismOptions{};
    auto s = testing::MakeSimScan(seed, "neutral", 2, 0, realism);
    const SurfaceIndex index(s.scan.V, s.scan.F);
    DpmapOptions o;
    o.size = 1024;
    DetailScore with{}, without{};
    double model_rms[2] = {0, 0};  // the fit before the follow stage: with the field, the modes alone
    for (bool follow : {true, false}) {
      ReferenceOptions ro;
      if (!follow) {  // the modes alone: neither the normal field nor the follow stage
        ro.follow_scale_mm = 0;
        ro.field_rms_mm = 0;
      }
      Registered reg = RegisterTu(seed, s, s.scan, ro, realism);
      auto map = ComputeDisplacement(reg.tu, index, o, &reg.reference.control);
      ASSERT_TRUE(map.ok()) << map.error().ToString();
      (follow ? with : without) = Score(reg.tu, *map, s, s.scan);
      std::printf(
          "%s neutral, seed %d, %s: correlation %.3f (narrow face %.3f), rebuild MAE %.4f mm, reference rms %.4f mm "
          "(model %.4f, offsets %.3f mm rms)\n",
          in_span ? "in-span" : "out-of-model", static_cast<int>(seed), follow ? "follow 4 mm" : "model only",
          (follow ? with : without).correlation, (follow ? with : without).narrow_correlation,
          (follow ? with : without).rebuild_mae_mm, reg.reference.rms_mm, reg.reference.model_rms_mm,
          reg.reference.follow_rms_mm);
      model_rms[follow ? 0 : 1] = reg.reference.model_rms_mm;
      if (follow) {
        EXPECT_LT(reg.reference.rms_mm, reg.reference.model_rms_mm);
        EXPECT_GT(reg.reference.follow_rms_mm, 0);
      }
    }
    if (in_span) {
      EXPECT_GE(with.correlation, 0.9);  // issue #4's bar
    } else {
      EXPECT_LE(with.rebuild_mae_mm, 0.15);     // issue #4's bar
      EXPECT_GT(without.rebuild_mae_mm, 0.15);  // what the model fit alone leaves
      // The normal field takes the face's departures the modes cannot (reference_surface.h): the fit
      // before the follow stage is at least halved (0.52 -> 0.09 mm at this stop).
      EXPECT_LT(model_rms[0], 0.5 * model_rms[1]);
    }
    EXPECT_GT(with.correlation, without.correlation);
  }
}

// An out-of-model subject's expression (seed 36, the neutral's subject above): its reference over the
// neutral's surface (ReferenceOptions::expression_over_neutral) carries the face's own shape, so the map
// rebuilds the scan within issue #4's 0.15 mm, and closer, with a higher correlation, than the
// template's modes around the neutral's coefficients (dev subjects: 0.040-0.092 mm against 0.12-0.25;
// reference_surface.h). The correlation itself stays far under the bar (printed; issue #12's note).
TEST(Dpmap, OutOfModelExpressionOverTheNeutral) {
  const sim::RealismOptions realism{};
  auto s = testing::MakeSimScan(36, "smile", 2, 0, realism);
  const SurfaceIndex index(s.scan.V, s.scan.F);
  DpmapOptions o;
  o.size = 1024;
  DetailScore over{}, modes{};
  for (bool over_neutral : {true, false}) {
    ReferenceOptions ro;
    ro.expression_over_neutral = over_neutral;
    Registered reg = RegisterTu(36, s, s.scan, ro, realism);
    auto map = ComputeDisplacement(reg.tu, index, o, &reg.reference.control);
    ASSERT_TRUE(map.ok()) << map.error().ToString();
    (over_neutral ? over : modes) = Score(reg.tu, *map, s, s.scan);
    std::printf(
        "out-of-model smile, seed 36, %s: correlation %.3f (narrow face %.3f), rebuild MAE %.4f mm, "
        "reference rms %.4f mm\n",
        over_neutral ? "over the neutral" : "modes around the neutral's", (over_neutral ? over : modes).correlation,
        (over_neutral ? over : modes).narrow_correlation, (over_neutral ? over : modes).rebuild_mae_mm,
        reg.reference.rms_mm);
  }
  EXPECT_LE(over.rebuild_mae_mm, 0.15);  // issue #4's bar
  EXPECT_LT(over.rebuild_mae_mm, modes.rebuild_mae_mm);
  EXPECT_GT(over.correlation, modes.correlation);
}

// With the true TU positions the extraction alone correlates better: what registration costs.
TEST(Dpmap, ExtractionOnTheTrueTuMesh) {
  auto s = testing::MakeSimScan(32, "smile", 2);
  Mesh tu{s.base_mm, Tmpl().mesh.F, Tmpl().mesh.UV, Tmpl().mesh.FUV};
  DpmapOptions o;
  o.size = 1024;
  auto map = ComputeDisplacement(tu, s.scan, o);
  ASSERT_TRUE(map.ok());
  DetailScore sc = Score(tu, *map, s, s.scan);
  std::printf("true TU: rebuild MAE %.4f mm, correlation %.3f\n", sc.rebuild_mae_mm, sc.correlation);
  EXPECT_LE(sc.rebuild_mae_mm, 0.05);
  EXPECT_GT(sc.correlation, 0.5);
}

// Holes, noise and outliers: texels over holes are invalid or filled, the rest still rebuild the scan.
// The scan's noise (sd 0.05 mm, per vertex) is larger than the neutral's detail (pores, sd ~0.014 mm)
// and lands in the map as detail would: the correlation is only printed (0.18 despiked, 0.11 not).
TEST(Dpmap, DegradedScan) {
  auto s = InSpanScan(33, "neutral", 2);
  Mesh raw = Despiked(Degrade(s.scan, TypicalDefects(s.landmarks_mm, 33)));
  Registered reg = RegisterTu(33, s, raw);
  DpmapOptions o;
  o.size = 512;
  auto map = ComputeDisplacement(reg.tu, raw, o, &reg.reference.control);
  ASSERT_TRUE(map.ok()) << map.error().ToString();
  DetailScore sc = Score(reg.tu, *map, s, raw);
  std::printf("degraded: valid %.3f filled %.4f rebuild MAE %.4f mm correlation %.3f\n", map->valid_fraction,
              map->filled_fraction, sc.rebuild_mae_mm, sc.correlation);
  EXPECT_LT(map->valid_fraction, 0.99);  // the holes show
  EXPECT_LE(sc.rebuild_mae_mm, 0.15 + 0.05);  // stated tolerance: +0.05 mm (noise sd 0.05 mm)
}

// A degraded expression (holes, noise, spikes), despiked as `recon` loads it: rebuilt within the stated
// tolerance, and correlated with the true detail as well as the noise allows. Per-vertex noise of sd
// 0.05 mm is larger than this scale's detail: on the scan with noise only (no spikes, no holes) the map
// correlates 0.39, the signal-to-noise bound; measured here 0.39 (0.21 with the spikes left in).
TEST(Dpmap, DegradedExpression) {
  auto s = InSpanScan(33, "smile", 2);
  Mesh raw = Despiked(Degrade(s.scan, TypicalDefects(s.landmarks_mm, 34)));
  Registered reg = RegisterTu(33, s, raw);
  DpmapOptions o;
  o.size = 1024;
  auto map = ComputeDisplacement(reg.tu, raw, o, &reg.reference.control);
  ASSERT_TRUE(map.ok()) << map.error().ToString();
  DetailScore sc = Score(reg.tu, *map, s, raw);
  std::printf("degraded smile: valid %.3f filled %.4f rebuild MAE %.4f mm correlation %.3f\n", map->valid_fraction,
              map->filled_fraction, sc.rebuild_mae_mm, sc.correlation);
  EXPECT_LT(map->valid_fraction, 0.99);       // the holes show
  EXPECT_LE(sc.rebuild_mae_mm, 0.15 + 0.05);  // the stated tolerance, as for the neutral
  EXPECT_GE(sc.correlation, 0.33);            // stated tolerance: the noise bound (0.39) less 0.06
}

TEST(Dpmap, FilesRoundTripAndRebuild) {
  auto s = testing::MakeSimScan(34, "neutral", 1);
  Mesh tu{s.base_mm, Tmpl().mesh.F, Tmpl().mesh.UV, Tmpl().mesh.FUV};
  DpmapOptions o;
  o.size = 256;
  auto map = ComputeDisplacement(tu, s.scan, o);
  ASSERT_TRUE(map.ok());
  ASSERT_TRUE(WriteDisplacementMap(Dir() / "rt", *map).ok());
  for (const char* f : {"rt.png", "rt.json", "rt.exr", "rt_mask.png"}) EXPECT_TRUE(fs::exists(Dir() / f)) << f;
  auto back = ReadDisplacementMap(Dir() / "rt");
  ASSERT_TRUE(back.ok()) << back.error().ToString();
  int size = 0;
  auto exr = ReadExr(Dir() / "rt.exr", &size);
  ASSERT_TRUE(exr.ok()) << exr.error().ToString();
  ASSERT_EQ(size, 256);
  double q = (map->max_mm - map->min_mm) / 65535.0, worst = 0;
  for (size_t i = 0; i < map->mm.size(); ++i) {
    EXPECT_EQ(back->valid[i], map->valid[i]);
    EXPECT_FLOAT_EQ((*exr)[i], map->mm[i]);
    if (map->valid[i]) worst = std::max(worst, std::abs(double(back->mm[i]) - map->mm[i]));
  }
  EXPECT_LE(worst, 0.5 * q + 1e-6);
  auto rebuilt = RebuildDetailed(tu, *back, 1);
  ASSERT_TRUE(rebuilt.ok());
  EXPECT_EQ(rebuilt->F.rows(), tu.F.rows() * 16 * 4);
  // A corrupted PNG is caught by the sidecar checksum.
  { std::ofstream(Dir() / "rt.png", std::ios::app) << "x"; }
  auto bad = ReadDisplacementMap(Dir() / "rt");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("checksum"), std::string::npos);
}

TEST(Dpmap, BadInputs) {
  auto s = testing::MakeSimScan(35, "neutral", 0);
  Mesh no_uv{s.base_mm, Tmpl().mesh.F, {}, {}};
  DpmapOptions o;
  o.size = 64;
  EXPECT_FALSE(ComputeDisplacement(no_uv, s.scan, o).ok());
  Mesh tu{s.base_mm, Tmpl().mesh.F, Tmpl().mesh.UV, Tmpl().mesh.FUV};
  Mesh far = s.scan;
  far.V.rowwise() += Eigen::RowVector3d(500, 0, 0);
  auto miss = ComputeDisplacement(tu, far, o);
  ASSERT_FALSE(miss.ok());
  EXPECT_NE(miss.error().message.find("registered"), std::string::npos);
  o.size = 3;
  EXPECT_FALSE(ComputeDisplacement(tu, s.scan, o).ok());
  o.size = 64;
  Mesh wrong_reference{s.base_mm.topRows(100), Tmpl().mesh.F.topRows(10), {}, {}};
  auto bad_ref = ComputeDisplacement(tu, s.scan, o, &wrong_reference);
  ASSERT_FALSE(bad_ref.ok());
  EXPECT_NE(bad_ref.error().message.find("reference"), std::string::npos);
  EXPECT_FALSE(ReadDisplacementMap(Dir() / "does-not-exist").ok());
}

// Development (not run by ctest; dev seeds only): the displacement map's correlation with the true
// detail against the reference's follow scale and the height smoothing's scale, on out-of-model
// subjects (the simulator's default; in-span ones too with FACERIG_DPMAP_DEV_IN_SPAN).
// FACERIG_DPMAP_DEV_SEEDS="411,412" (default 411), FACERIG_DPMAP_DEV_FOLLOW="0,4" (mm),
// FACERIG_DPMAP_DEV_SCALES="32" (mm), FACERIG_DPMAP_DEV_ITERATIONS (the follow stage's rounds),
// FACERIG_DPMAP_DEV_NEUTRAL_ONLY.
TEST(Dpmap, DISABLED_SmoothScaleSweep) {
  auto list = [](const char* env, const char* def) {
    std::vector<double> v;
    std::stringstream ss(std::getenv(env) ? std::getenv(env) : def);
    std::string tok;
    while (std::getline(ss, tok, ',')) v.push_back(std::strtod(tok.c_str(), nullptr));
    return v;
  };
  std::vector<bool> spans{false};
  if (std::getenv("FACERIG_DPMAP_DEV_IN_SPAN")) spans.push_back(true);
  for (double seedd : list("FACERIG_DPMAP_DEV_SEEDS", "411")) {
    const auto seed = static_cast<uint64_t>(seedd);
    for (bool in_span : spans) {
      sim::RealismOptions realism = in_span ? sim::RealismOptions::InSpan() : sim::RealismOptions{};
      // FACERIG_DPMAP_DEV_REALISM=abc: out-of-model shape a, performance b, head pose c (1 on, 0 off).
      if (const char* bits = std::getenv("FACERIG_DPMAP_DEV_REALISM"); bits && !in_span && std::strlen(bits) == 3)
        realism = {bits[0] == '1', bits[1] == '1', bits[2] == '1'};
      std::vector<std::string> exprs{"neutral"};
      if (!std::getenv("FACERIG_DPMAP_DEV_NEUTRAL_ONLY")) exprs = {"neutral", "smile", "brow_raiser"};
      for (const std::string& expr : exprs) {
        // FACERIG_DPMAP_DEV_LEVELS: the simulated skin's Loop levels (2 = test scale; the scan's facets
        // are the sim's base shape, and shrink 4x per level).
        const int levels =
            std::getenv("FACERIG_DPMAP_DEV_LEVELS") ? std::atoi(std::getenv("FACERIG_DPMAP_DEV_LEVELS")) : 2;
        auto s = testing::MakeSimScan(seed, expr, levels, 0, realism);
        const SurfaceIndex index(s.scan.V, s.scan.F);
        for (double follow : list("FACERIG_DPMAP_DEV_FOLLOW", "0,4")) {
          ReferenceOptions ro;
          ro.follow_scale_mm = follow;
          // FACERIG_DPMAP_DEV_BASE_LEVELS: the reference's Loop levels and the map's base_levels.
          const int base_levels = std::getenv("FACERIG_DPMAP_DEV_BASE_LEVELS")
                                      ? std::atoi(std::getenv("FACERIG_DPMAP_DEV_BASE_LEVELS"))
                                      : 2;
          ro.levels = base_levels;
          if (const char* ov = std::getenv("FACERIG_DPMAP_DEV_OVER_NEUTRAL")) ro.expression_over_neutral = ov[0] == '1';
          if (const char* it = std::getenv("FACERIG_DPMAP_DEV_ITERATIONS")) ro.follow_iterations = std::atoi(it);
          if (const char* rf = std::getenv("FACERIG_DPMAP_DEV_REFERENCE_FIELD")) {  // rms[,support[,spacing]]
            std::stringstream fs(rf);
            std::string tok;
            if (std::getline(fs, tok, ',')) ro.field_rms_mm = std::strtod(tok.c_str(), nullptr);
            if (std::getline(fs, tok, ',')) ro.field_support_mm = std::strtod(tok.c_str(), nullptr);
            if (std::getline(fs, tok, ',')) ro.field_spacing_mm = std::strtod(tok.c_str(), nullptr);
          }

          Registered reg = RegisterTu(seed, s, s.scan, ro, realism);
          for (double scale : list("FACERIG_DPMAP_DEV_SCALES", "32")) {
            DpmapOptions o;
            o.size = 1024;
            o.base_levels = base_levels;
            o.smooth.scale_mm = scale;
            auto map = ComputeDisplacement(reg.tu, index, o, &reg.reference.control);
            ASSERT_TRUE(map.ok()) << map.error().ToString();
            DetailScore sc = Score(reg.tu, *map, s, s.scan);
            std::printf(
                "seed %d %-8s %-12s follow %4.1f scale %4.1f: correlation %.3f, rebuild MAE %.4f, "
                "reference rms %.3f (model %.3f, offsets %.3f); truth sd %.4f, map sd %.4f, |error| p50 %.4f p90 %.4f "
                "p99 %.4f; "
                "narrow face correlation %.3f\n",
                static_cast<int>(seed), in_span ? "in-span" : "OOM", expr.c_str(), follow, scale, sc.correlation,
                sc.rebuild_mae_mm, reg.reference.rms_mm, reg.reference.model_rms_mm, reg.reference.follow_rms_mm,
                sc.truth_sd_mm, sc.map_sd_mm, sc.err_p50_mm, sc.err_p90_mm, sc.err_p99_mm, sc.narrow_correlation);
            std::fflush(stdout);
          }
        }
      }
    }
  }
}

}  // namespace
}  // namespace facerig::recon
