// Registration speed: the 11k-vertex (26k-class ICT) template against dense synthetic scans.
//   build/recon/register/register_bench --benchmark_filter=Nicp
// Reported: wall time of the whole RegisterScan (landmarks, rigid ICP, shape model, NICP) and, as
// counters, the NICP part alone (closest points + solves) and the scan's triangle count.
#include <benchmark/benchmark.h>

#include <chrono>

#include "recon/register/register.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() {
  static Template* t = new Template(std::move(*LoadTemplate()));
  return *t;
}

void BM_Register(benchmark::State& state) {
  const int levels = static_cast<int>(state.range(0));
  const int modes = static_cast<int>(state.range(1));
  auto s = testing::MakeSimScan(61, "neutral", levels);
  SurfaceIndex index(s.scan.V, s.scan.F);
  RegisterOptions o;
  o.model.modes = modes;
  double nicp = 0;
  int solves = 0;
  for (auto _ : state) {
    auto r = RegisterScan(Tmpl(), index, s.landmarks_mm, o);
    if (!r.ok()) state.SkipWithError(r.error().ToString().c_str());
    nicp = r->nicp.seconds_closest + r->nicp.seconds_solve;
    solves = r->nicp.steps;
  }
  state.counters["scan_triangles"] = static_cast<double>(s.scan.F.rows());
  state.counters["nicp_s"] = nicp;
  state.counters["nicp_solves"] = solves;
}
// levels 3: 1.4 M triangles; 4: 5.7 M (the >= 2 M class); modes 100 (default) and 20 (NICP does more).
BENCHMARK(BM_Register)->Args({3, 100})->Args({4, 100})->Args({4, 20})->Unit(benchmark::kSecond)->Iterations(1);

void BM_SurfaceIndexBuild(benchmark::State& state) {
  auto s = testing::MakeSimScan(62, "neutral", static_cast<int>(state.range(0)));
  for (auto _ : state) {
    SurfaceIndex index(s.scan.V, s.scan.F);
    benchmark::DoNotOptimize(&index);
  }
  state.counters["scan_triangles"] = static_cast<double>(s.scan.F.rows());
}
BENCHMARK(BM_SurfaceIndexBuild)->Arg(4)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
