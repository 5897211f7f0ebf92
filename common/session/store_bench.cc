// SQLite write rate of the store: image state updates (the hot path of downloads, one transaction
// each, WAL, synchronous=NORMAL as configured) and whole-capture inserts (68 images in one transaction).
//   build/common/session/store_bench
#include <benchmark/benchmark.h>

#include <filesystem>

#include "common/session/store.h"

namespace facerig::session {
namespace {
namespace fs = std::filesystem;

std::unique_ptr<Store> Fresh() {
  fs::path p = fs::temp_directory_path() / "facerig_store_bench.sqlite";
  fs::remove(p);
  fs::remove(p.string() + "-wal");
  return std::move(Store::Open(p)).value();
}

std::vector<ImageRow> Images() {
  std::vector<ImageRow> imgs(68);
  for (int i = 0; i < 68; ++i) {
    imgs[i].camera_index = i;
    imgs[i].serial = "SN" + std::to_string(i);
    imgs[i].position = "P" + std::to_string(i);
  }
  return imgs;
}

void BM_CreateCapture(benchmark::State& state) {
  auto s = Fresh();
  int n = 0;
  for (auto _ : state) {
    CaptureRow c;
    c.kind = "calibration";
    c.trigger_id = "T" + std::to_string(n++);
    c.status = CaptureStatus::kFiring;
    c.wall_time = "x";
    benchmark::DoNotOptimize(s->CreateCapture(c, Images()));
  }
  state.counters["captures_per_s"] = benchmark::Counter(state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_CreateCapture)->Unit(benchmark::kMillisecond);

void BM_ImageStateUpdate(benchmark::State& state) {
  auto s = Fresh();
  CaptureRow c;
  c.kind = "calibration";
  c.trigger_id = "T";
  c.status = CaptureStatus::kFiring;
  c.wall_time = "x";
  int64_t id = *s->CreateCapture(c, Images());
  auto rows = *s->ImagesOf(id);
  size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(s->SetImageState(rows[i++ % rows.size()].id, ImageState::kDownloaded));
  }
  state.counters["writes_per_s"] = benchmark::Counter(state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ImageStateUpdate)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace facerig::session

BENCHMARK_MAIN();
