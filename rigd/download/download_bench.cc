// Download pipeline throughput against the configured USB bandwidth: 68 sim bodies on the rig's 8
// buses, one exposure each, then Downloader::FetchCapture (bus slots, JPEG check, atomic write + fsync,
// sha256, read-back verify, card delete). Reports MB/s, the ratio to the buses' aggregate bandwidth and
// where the rest of the wall time went.
//   build/rigd/download/download_bench
//
// Counters (per timed capture):
//   of_aggregate          MB/s over (buses x bus_mb_per_s): #16's bar is >= 0.95 at 10 and 35 MB/s.
//   of_busiest_bus_bound  the busiest bus's transfer time over the wall time (1 = the bus is the only
//                         cost); of_aggregate / of_busiest_bus_bound = UsbBalance(rig) (0.983 shipped).
//   startup_ms            FetchCapture's call to the first byte on a bus.
//   max_bus_gaps_ms       the idle time of the bus that idled most between its first and last byte.
//   tail_ms               the last byte on any bus to FetchCapture's return (the last files' write,
//                         fsync, verify and card delete).
//   first_capture_ms      the untimed first capture after start (cold allocator, page cache, SQLite).
#include <benchmark/benchmark.h>

#include <filesystem>
#include <map>

#include "common/fs/atomic_file.h"
#include "rigd/download/downloader.h"
#include "rigd/sim/sim_backend.h"
#include "rigd/usb/port_control.h"
#include "rigd/usb/recovery.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

struct CaptureTimes {
  double wall_ms = 0, startup_ms = 0, tail_ms = 0, max_gap_ms = 0;
  uint64_t bytes = 0;
  bool all_verified = false;
};

// One capture: every body exposes, the bench waits until every card has its file (exposure and card
// writes are not the pipeline), then one FetchCapture, timed. `hang_first`: the first body hangs just
// before the download and a USB reset cures it.
CaptureTimes OneCapture(sim::SimWorld& world, const RigSpec& rig, Store& store, Downloader& d, const fs::path& dir,
                        int n, bool hang_first) {
  CaptureRow row;
  row.kind = "calibration";
  row.trigger_id = "B" + std::to_string(n);
  row.status = CaptureStatus::kDownloading;
  row.wall_time = "x";
  row.folder = (dir / "out" / row.trigger_id).string();
  std::vector<ImageRow> imgs(rig.cameras.size());
  for (size_t i = 0; i < imgs.size(); ++i) {
    imgs[i].camera_index = static_cast<int>(i);
    imgs[i].serial = rig.cameras[i].serial;
    imgs[i].position = rig.cameras[i].position;
  }
  row.id = *store.CreateCapture(row, imgs);
  auto rows = *store.ImagesOf(row.id);
  MonoNs now = NowMono();
  for (size_t i = 0; i < rig.cameras.size(); ++i) world.Release(static_cast<int>(i), now);
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    while (world.ListFiles(static_cast<int>(i))->empty()) SleepUntilMono(NowMono() + MsToNs(10));
  }
  const uint64_t bytes0 = d.bytes_written();
  if (hang_first) {
    sim::Fault hang{sim::FaultKind::kHang, rig.cameras[0].serial};
    hang.cure = sim::Cure::kReset;
    (void)world.Inject(hang);
  }
  world.ResetBusActivity();
  const MonoNs call = NowMono();
  DownloadResult res = d.FetchCapture(row, rows, NowMono() + MsToNs(5000));
  const MonoNs back = NowMono();
  CaptureTimes t;
  t.wall_ms = NsToMs(back - call);
  MonoNs first = back, last = call;
  for (const UsbBusLoad& l : UsbBusLoads(rig)) {
    auto a = world.BusActivityOf(l.bus);
    first = std::min(first, a.first_start);
    last = std::max(last, a.last_end);
    t.max_gap_ms = std::max(t.max_gap_ms, NsToMs(a.last_end - a.first_start - a.busy_ns));
  }
  t.startup_ms = NsToMs(first - call);
  t.tail_ms = NsToMs(back - last);
  t.bytes = d.bytes_written() - bytes0;
  t.all_verified = res.verified == static_cast<int>(rows.size());
  fs::remove_all(row.folder);
  return t;
}

void BM_FetchCapture(benchmark::State& state) {
  const double bus_mb_per_s = static_cast<double>(state.range(0));
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, true);
  fs::path dir = fs::temp_directory_path() / "facerig_download_bench";
  fs::remove_all(dir);
  sim::SimOptions o;
  o.image_scale = 0.25;  // JPEG bytes scale with the pixels: 1.5 MB frontal, 0.56 MB side files
  o.write_ms = 1;
  o.bus_mb_per_s = bus_mb_per_s;
  sim::SimWorld world(rig, o, dir, sim::MakePatternSource(1));
  std::vector<std::unique_ptr<CameraWorker>> workers;
  std::vector<CameraWorker*> ptrs;
  for (const auto& c : rig.cameras) {
    workers.push_back(std::make_unique<CameraWorker>(c, std::move(MakeSimCamera(c, &world)).value(), true));
    (void)workers.back()->Connect();
    ptrs.push_back(workers.back().get());
  }
  auto store = std::move(Store::Open(dir / "bench.sqlite")).value();
  Downloader d(
      DownloadOptions{}, 1, store.get(), ptrs, [dir](const fs::path&) { return FreeBytes(dir); }, nullptr);
  // Second argument 1: one body (F00) hangs before each capture's download and a USB reset cures it:
  // capture-to-verified with the recovery ladder at its default timings.
  const bool recovering = state.range(1) != 0;
  auto ports = MakeSimPortControl(&world);
  RecoveryLadder ladder(ports.get(), UsbRecoveryOptions{}, nullptr);
  if (recovering) d.SetRecovery(&ladder);
  const auto loads = UsbBusLoads(rig);
  double busiest_mb = 0;
  for (const UsbBusLoad& l : loads) busiest_mb = std::max(busiest_mb, l.mb * o.image_scale * o.image_scale);
  int n = 0;
  // A daemon's first capture after start can be slower (cold allocator, page cache and SQLite); a
  // session's captures are the steady state, so the first one is reported apart and not timed.
  const CaptureTimes cold = OneCapture(world, rig, *store, d, dir, n++, recovering);
  double startup_ms = 0, tail_ms = 0, gap_ms = 0;
  for (auto _ : state) {
    CaptureTimes t = OneCapture(world, rig, *store, d, dir, n++, recovering);
    state.SetIterationTime(t.wall_ms / 1e3);
    if (!t.all_verified) state.SkipWithError("not every image verified");
    state.SetBytesProcessed(state.bytes_processed() + static_cast<int64_t>(t.bytes));
    startup_ms += t.startup_ms;
    tail_ms += t.tail_ms;
    gap_ms += t.max_gap_ms;
  }
  const double iters = static_cast<double>(state.iterations());
  const double aggregate = bus_mb_per_s * static_cast<double>(loads.size());
  state.counters["bus_aggregate_MBps"] = aggregate;
  state.counters["MBps"] =
      benchmark::Counter(static_cast<double>(state.bytes_processed()) / 1e6, benchmark::Counter::kIsRate);
  state.counters["of_aggregate"] =
      benchmark::Counter(static_cast<double>(state.bytes_processed()) / 1e6 / aggregate, benchmark::Counter::kIsRate);
  state.counters["of_busiest_bus_bound"] =
      benchmark::Counter(busiest_mb / bus_mb_per_s * iters, benchmark::Counter::kIsRate);
  state.counters["startup_ms"] = startup_ms / iters;
  state.counters["tail_ms"] = tail_ms / iters;
  state.counters["max_bus_gaps_ms"] = gap_ms / iters;
  state.counters["first_capture_ms"] = cold.wall_ms;
  fs::remove_all(dir);
}
BENCHMARK(BM_FetchCapture)
    ->Args({10, 0})
    ->Args({35, 0})
    ->Args({200, 0})
    ->Args({35, 1})
    ->Iterations(5)
    ->Unit(benchmark::kMillisecond)
    ->UseManualTime();

}  // namespace
}  // namespace facerig::rigd

BENCHMARK_MAIN();
