// Displacement-map speed at the full 4096^2 (and 2048^2) on a registered synthetic scan.
//   build/recon/dpmap/dpmap_bench
#include <benchmark/benchmark.h>

#include "recon/dpmap/displacement.h"
#include "recon/register/register.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

struct Data {
  testing::SimScan s;
  Mesh tu;
};
const Data& D() {
  static Data* d = [] {
    auto* x = new Data{testing::MakeSimScan(63, "smile", 3), {}};
    auto t = LoadTemplate();
    SurfaceIndex index(x->s.scan.V, x->s.scan.F);
    // The true TU positions: the benchmark measures the map, not registration.
    x->tu = t->mesh;
    x->tu.V = x->s.base_mm;
    return x;
  }();
  return *d;
}

void BM_Dpmap(benchmark::State& state) {
  const Data& d = D();
  DpmapOptions o;
  o.size = static_cast<int>(state.range(0));
  for (auto _ : state) {
    auto m = ComputeDisplacement(d.tu, d.s.scan, o);
    if (!m.ok()) state.SkipWithError(m.error().ToString().c_str());
    benchmark::DoNotOptimize(m->mm.data());
  }
  state.counters["scan_triangles"] = static_cast<double>(d.s.scan.F.rows());
}
BENCHMARK(BM_Dpmap)->Arg(2048)->Arg(4096)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
