// Rigging speed: one simulated identity's 52 blendshapes from its 20 TU meshes (the goal:
// <= 30 s per identity on 2 cores; FaceScape's toolkit: about 45 minutes). The meshes are made once,
// outside the timing.
//   build/recon/rig/rig_bench
#include <benchmark/benchmark.h>

#include "common/protocol/expression_protocol.h"
#include "recon/rig/example_rig.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

void BM_RigOneIdentity(benchmark::State& state) {
  const Template& t = testing::SharedTemplate();
  auto g = MakeGenericRig(t);
  std::vector<RigExpression> in;
  std::vector<std::string> others;
  for (const auto& name : FaceScapeProtocol()) {
    in.push_back({name, testing::MakeSimScan(1701, name, 1).base_mm});
    if (name != "neutral") others.push_back(name);
  }
  auto nominal = ProtocolRigWeights(testing::World().expressions, others);
  RigOptions o;
  o.threads = static_cast<int>(state.range(0));
  double worst = 0;
  for (auto _ : state) {
    auto r = RigSubject(t, *g, in, *nominal, o);
    if (!r.ok()) {
      state.SkipWithError(r.error().ToString().c_str());
      return;
    }
    worst = *std::max_element(r->residual_mm.begin(), r->residual_mm.end());
  }
  state.counters["worst_residual_mm"] = worst;
}
BENCHMARK(BM_RigOneIdentity)->Arg(2)->Arg(1)->Unit(benchmark::kSecond)->Iterations(2);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
