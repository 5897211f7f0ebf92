// Displacement-map speed at the full 4096^2 (and 2048^2) on a synthetic scan (level 3, 1.4 M
// triangles) with its reference surface, given the scan's index (built once per scan by recon
// session; BM_ScanIndex times it).
//   build/recon/dpmap/dpmap_bench
#include <benchmark/benchmark.h>

#include "recon/dpmap/displacement.h"
#include "recon/register/reference_surface.h"
#include "recon/register/register.h"

#include <memory>
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

struct Data {
  testing::SimScan s;
  Mesh tu;
  std::unique_ptr<SurfaceIndex> index;  // built once, as registration leaves it for the map
  ReferenceSurface reference;
};
const Data& D() {
  static Data* d = [] {
    auto* x = new Data{testing::MakeSimScan(63, "smile", 3), {}, {}, {}};
    auto t = LoadTemplate();
    x->index = std::make_unique<SurfaceIndex>(x->s.scan.V, x->s.scan.F);
    // The true TU positions: the benchmark measures the map, not registration.
    x->tu = t->mesh;
    x->tu.V = x->s.base_mm;
    const auto* def = sim::FindExpression(testing::World().expressions, "smile");
    auto ref = FitReferenceSurface(*t, *x->index, x->tu, &def->weights, nullptr, {});
    if (!ref.ok()) throw std::runtime_error(ref.error().ToString());
    x->reference = std::move(*ref);
    return x;
  }();
  return *d;
}

void BM_Dpmap(benchmark::State& state) {
  const Data& d = D();
  DpmapOptions o;
  o.size = static_cast<int>(state.range(0));
  for (auto _ : state) {
    auto m = ComputeDisplacement(d.tu, *d.index, o, &d.reference.control);
    if (!m.ok()) state.SkipWithError(m.error().ToString().c_str());
    benchmark::DoNotOptimize(m->mm.data());
  }
  state.counters["scan_triangles"] = static_cast<double>(d.s.scan.F.rows());
}
BENCHMARK(BM_Dpmap)->Arg(2048)->Arg(4096)->Unit(benchmark::kSecond)->Iterations(3);

// The scan's BVH, which recon session builds once for landmarks, registration and the map.
void BM_ScanIndex(benchmark::State& state) {
  const Data& d = D();
  for (auto _ : state) {
    SurfaceIndex index(d.s.scan.V, d.s.scan.F);
    benchmark::DoNotOptimize(&index);
  }
  state.counters["scan_triangles"] = static_cast<double>(d.s.scan.F.rows());
}
BENCHMARK(BM_ScanIndex)->Unit(benchmark::kSecond)->Iterations(3);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
