// Deadline error of the fire scheduler: how late each release line is set against its planned
// instant, idle and with every core busy (one normal-priority burner per core), plans 200 ms apart.
// Reports p50/p99/max lateness in microseconds.
//   build/rigd/trigger/trigger_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <atomic>
#include <thread>

#include "rigd/trigger/trigger.h"

namespace facerig::rigd {
namespace {

class NullDriver : public LineDriver {
 public:
  Status SetRelease(const std::vector<int>&, bool) override { return OkStatus(); }
  Status SetFocus(bool) override { return OkStatus(); }
};

void BM_FireDeadlineError(benchmark::State& state) {
  const bool load = state.range(0) != 0;
  std::atomic<bool> stop{false};
  std::vector<std::thread> burners;
  if (load) {
    for (unsigned i = 0; i < std::max(1u, std::thread::hardware_concurrency()); ++i) {
      burners.emplace_back([&] {
        volatile double x = 1;
        while (!stop) x = x * 1.0000001 + 1e-9;
      });
    }
  }
  FireScheduler s(/*realtime=*/true);
  NullDriver d;
  std::vector<double> late_us;
  int shifts = 0;
  for (auto _ : state) {
    // Plans spaced like captures (downloads take longer than this): back-to-back plans would keep the
    // spinning RT thread at ~100 % of a core and run into the kernel's RT throttling (95 % per second).
    state.PauseTiming();
    SleepUntilMono(NowMono() + MsToNs(200));
    state.ResumeTiming();
    MonoNs t0 = NowMono() + MsToNs(5);
    std::vector<Release> plan;
    for (int i = 0; i < 68; ++i) plan.push_back({i, t0 + MsToNs(i < 30 ? 35 + i * 0.1 : i * 0.1)});
    auto r = s.Run(plan, d, MsToNs(1));
    for (size_t i = 0; i < plan.size(); ++i) late_us.push_back(double(r->fired_ns[i] - plan[i].at_ns) / 1e3);
    shifts += r->shift_ns > 0;
  }
  stop = true;
  for (auto& b : burners) b.join();
  std::sort(late_us.begin(), late_us.end());
  auto q = [&](double p) { return late_us[std::min(late_us.size() - 1, size_t(p * late_us.size()))]; };
  state.counters["p50_us"] = q(0.5);
  state.counters["p99_us"] = q(0.99);
  state.counters["max_us"] = late_us.back();
  state.counters["rt"] = s.realtime_active() ? 1 : 0;
  state.counters["shifted_plans"] = shifts;
}
BENCHMARK(BM_FireDeadlineError)->Arg(0)->Arg(1)->Iterations(100)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace facerig::rigd

BENCHMARK_MAIN();
