// From the 68 photos to TU meshes on the simulated rig, scored against its truth: issue #15's scan bars
// and its registration bars on MVS scans with detected landmarks, at 1/8 and 1/4 of full resolution.
// Three subjects whose seeds no test uses (621-623: out-of-model shape, each take's own pose and
// performance), each neutral + smile, mouth_stretch, brow_raiser. Per capture, as `recon session` does it:
//   multi-view stereo (RunMvs; the photos carry the rig's true cameras, so the calibration's error is
//   left out: its own bars are rig_calibration_test's), the scan read back as the session reads it
//   (LoadScan: repaired, despiked), automatic landmarks (AutoLandmarksOf; the trained model of the ctest
//   fixture landmark_model, or FACERIG_LANDMARK_MODEL), registration with detected landmarks (an
//   expression from the subject's neutral TU and the protocol's nominal weights, guided by the stable
//   landmarks); then scored: the scan DTU-style against the dense truth (CompareScanToTruth), the TU
//   mesh against the base truth (CompareToTruth). One line per capture, and counters: captures whose
//   scan / TU mesh is within the bars, the median and worst TU face mean, seconds per capture.
//   build/recon/session/capture_accuracy_bench --benchmark_filter=/8   (about 4 min a capture on 2 cores)
//   FACERIG_BENCH_SEEDS=621,622,623 FACERIG_BENCH_EXPRESSIONS=neutral ... --benchmark_filter=/4   (a part)
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "common/protocol/expression_protocol.h"
#include "common/session/store.h"
#include "recon/detect/face_landmarker.h"
#include "recon/eval/scan_error.h"
#include "recon/eval/truth_error.h"
#include "recon/mvs/mvs.h"
#include "recon/session/capture_stages.h"
#include "recon/testing/rig_capture.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

void BM_PhotosToTuMeshes(benchmark::State& state) {
  const double scale = 1.0 / double(state.range(0));
  const Template& tmpl = testing::SharedTemplate();
  auto model = FaceLandmarker::Load(testing::LandmarkModelPath());
  if (!model.ok()) {
    state.SkipWithError((model.error().ToString() + " (train it: ctest -R landmark_model)").c_str());
    return;
  }
  auto defs = LoadExpressions(fs::path(FACERIG_SOURCE_DIR) / "config/expressions.json", tmpl.model->expression_names);
  if (!defs.ok()) {
    state.SkipWithError(defs.error().ToString().c_str());
    return;
  }
  // FACERIG_BENCH_SEEDS / FACERIG_BENCH_EXPRESSIONS (comma lists) run a part of the set, e.g. the
  // neutrals only at 1/4 (an expression needs its subject's neutral, which runs first).
  auto list = [](const char* env, std::vector<std::string> all) {
    const char* v = std::getenv(env);
    return v && *v ? session::SplitFlags(v) : all;
  };
  std::vector<std::string> expressions =
      list("FACERIG_BENCH_EXPRESSIONS", {"neutral", "smile", "mouth_stretch", "brow_raiser"});
  if (std::find(expressions.begin(), expressions.end(), "neutral") == expressions.end()) {
    expressions.insert(expressions.begin(), "neutral");
  }
  std::vector<uint64_t> seeds;
  for (const auto& s : list("FACERIG_BENCH_SEEDS", {"621", "622", "623"})) seeds.push_back(std::stoull(s));
  const TruthBars bars;
  for (auto _ : state) {
    int captures = 0, scans_within = 0, tu_within = 0;
    std::vector<double> means;
    double seconds = 0;
    for (uint64_t seed : seeds) {
      Mesh neutral_tu;
      for (const auto& name : expressions) {
        const auto t0 = std::chrono::steady_clock::now();
        testing::RigCapture cap = testing::RenderRigCapture(seed, name, scale);
        const fs::path ws = fs::path(FACERIG_BINARY_DIR) / "bench-tmp" /
                            fmt::format("capture_accuracy_{}_{}_{}", state.range(0), seed, name);
        fs::remove_all(ws);
        Mesh mvs_scan;
        auto rep = RunMvs(cap.photos, ws, {}, &mvs_scan);
        if (!rep.ok() || !WriteMesh(ws / "scan.ply", mvs_scan).ok()) {
          state.SkipWithError(
              fmt::format("{} {}: mvs: {}", seed, name, rep.ok() ? "write" : rep.error().ToString()).c_str());
          return;
        }
        const auto t_mvs = std::chrono::steady_clock::now();
        auto scan = LoadScan(ws / "scan.ply", LengthUnit::kMillimetre);
        if (!scan.ok()) {
          state.SkipWithError(scan.error().ToString().c_str());
          return;
        }
        SurfaceIndex index(scan->V, scan->F);
        auto lm = AutoLandmarksOf(cap.photos, *model, &index);
        if (!lm.ok()) {
          state.SkipWithError(fmt::format("{} {}: landmarks: {}", seed, name, lm.error().ToString()).c_str());
          return;
        }
        RegisterOptions ro;
        ro.landmark_source = LandmarkSource::kDetected;
        ro.expression_mobile_landmarks = false;  // as recon session does with detected landmarks
        std::optional<ExpressionStart> start;
        if (name != "neutral") {
          const ExpressionDef* d = FindExpression(*defs, name);
          auto s = MakeExpressionStart(tmpl, neutral_tu.V, d ? d->weights : std::map<std::string, double>{});
          if (!s.ok()) {
            state.SkipWithError(s.error().ToString().c_str());
            return;
          }
          start = std::move(*s);
        }
        auto reg = RegisterScan(tmpl, index, lm->landmarks, lm->confidence, ro, start ? &*start : nullptr);
        if (!reg.ok()) {
          state.SkipWithError(fmt::format("{} {}: register: {}", seed, name, reg.error().ToString()).c_str());
          return;
        }
        if (name == "neutral") neutral_tu = reg->tu;
        seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        // Scoring (truth).
        const auto& dense = cap.scene->dense();
        const auto& rm = cap.scene->render_mesh();
        std::vector<char> observed =
            TruthObservability(dense.positions, dense.normals, cap.Cameras(), rm.positions, rm.triangles, 2);
        ScanErrorOptions eo;
        const ScanBars scan_bars;
        eo.complete_within_mm = scan_bars.complete_within_fp * cap.footprint_mm;
        auto se = CompareScanToTruth(tmpl, scan->V, scan->F, dense.positions, dense.triangles, cap.scene->base_mm(),
                                     observed, eo);
        auto te = CompareToTruth(tmpl, reg->tu.V, cap.scene->base_mm());
        if (!se.ok() || !te.ok()) {
          state.SkipWithError((se.ok() ? te.error() : se.error()).ToString().c_str());
          return;
        }
        const bool scan_ok = ScanTruthReport{*se, cap.footprint_mm, scan_bars}.Within();
        ++captures;
        scans_within += scan_ok;
        tu_within += te->Within(bars);
        means.push_back(te->face_mean_mm);
        std::printf(
            "1/%ld seed %lu %-13s footprint %.3f | scan accuracy median %.3f p90 %.3f, completeness %.3f%s | TU face "
            "mean %.3f (rigid %.3f), worst landmark %d %.2f mm%s | mvs %.0f s, landmarks + register %.0f s\n",
            long(state.range(0)), static_cast<unsigned long>(seed), name.c_str(), cap.footprint_mm,
            se->accuracy_median_mm, se->accuracy_p90_mm, se->completeness_fraction, scan_ok ? "" : " OVER",
            te->face_mean_mm, te->face_mean_rigid_mm, te->worst_landmark, te->landmark_max_mm(),
            te->Within(bars) ? "" : " OVER", std::chrono::duration<double>(t_mvs - t0).count(),
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t_mvs).count());
        std::fflush(stdout);
      }
    }
    std::sort(means.begin(), means.end());
    state.counters["captures"] = captures;
    state.counters["scans_within"] = scans_within;
    state.counters["tu_within"] = tu_within;
    state.counters["tu_face_mean_median_mm"] = means[means.size() / 2];
    state.counters["tu_face_mean_worst_mm"] = means.back();
    state.counters["s_per_capture"] = seconds / captures;
  }
}
BENCHMARK(BM_PhotosToTuMeshes)->Arg(8)->Arg(4)->Unit(benchmark::kSecond)->UseRealTime()->Iterations(1);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
