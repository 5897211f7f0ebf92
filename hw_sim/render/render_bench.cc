// Render time per view (frontal F14, 2x2 supersampling, all cores) at 1/8 and 1/2 scale, for skin
// subdivision levels 2 and 3, plus scene build time and peak memory (max RSS).
//   build/hw_sim/render/render_bench
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <filesystem>

#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/render_source.h"

namespace facerig::sim {
namespace {
namespace fs = std::filesystem;

const IctModel& Model() {
  static IctModel m = std::move(LoadIctModel(DefaultIctDir())).value();
  return m;
}

double MaxRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

void BM_RenderView(benchmark::State& state) {
  const double scale = 1.0 / static_cast<double>(state.range(0));
  const int levels = static_cast<int>(state.range(1));
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, false);
  auto exprs = *LoadExpressions(fs::path(FACERIG_SOURCE_DIR) / "config/expressions.json");
  Scene3d scene(Model(), MakeSubject(7, 100), FindExpression(exprs, "smile"), SceneOptions{levels});
  RigCamera cam = MakeRigCameras(rig, RigTarget(Model()))[14].Scaled(scale);
  RenderOptions o;
  for (auto _ : state) {
    Image8 img = scene.renderer().Render(cam, o);
    benchmark::DoNotOptimize(img.rgb.data());
  }
  state.counters["width"] = cam.width;
  state.counters["triangles"] = static_cast<double>(scene.render_mesh().triangles.rows());
  state.counters["max_rss_MB"] = MaxRssMb();
}
BENCHMARK(BM_RenderView)->Args({8, 2})->Args({8, 3})->Args({2, 2})->Args({2, 3})->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_BuildScene(benchmark::State& state) {
  auto exprs = *LoadExpressions(fs::path(FACERIG_SOURCE_DIR) / "config/expressions.json");
  for (auto _ : state) {
    Scene3d scene(Model(), MakeSubject(7, 100), FindExpression(exprs, "smile"), SceneOptions{static_cast<int>(state.range(0))});
    state.counters["dense_vertices"] = static_cast<double>(scene.dense().positions.rows());
  }
  state.counters["max_rss_MB"] = MaxRssMb();
}
BENCHMARK(BM_BuildScene)->Arg(2)->Arg(3)->Arg(4)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace facerig::sim

BENCHMARK_MAIN();
