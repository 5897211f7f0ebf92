// Download pipeline throughput against the configured USB bandwidth: 68 sim bodies on the rig's 8
// buses, one exposure each, then Downloader::FetchCapture (bus slots, JPEG check, atomic write + fsync,
// sha256, read-back verify, card delete). Reports MB/s, the ratio to the buses' aggregate bandwidth and
// where the rest of the wall time went.
//   build/rigd/download/download_bench                         (all cases, about 4 min)
//   build/rigd/download/download_bench --benchmark_filter=size_pct:100   (the rig's full-size files)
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
#include <unistd.h>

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

// The download moves bytes, not pixels: each photo is the sim's pattern at 1/8 of the shot's pixels,
// padded (as the pattern source pads every photo) to the shot's realistic file size. The files have the
// sizes, JPEG structure and EXIF of the bodies' own, without minutes of encoding 45-megapixel frames
// before each capture (the card writes are not timed).
class SmallPixelsSource : public sim::ImageSource {
 public:
  Result<std::string> Capture(const sim::Shot& shot) override {
    sim::Shot s = shot;
    s.width_px = std::max(16, shot.width_px / 8);
    s.height_px = std::max(16, shot.height_px / 8);
    return inner_->Capture(s);
  }

 private:
  std::unique_ptr<sim::ImageSource> inner_ = sim::MakePatternSource(1);
};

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
  // The sim's cards are files on the host's disk: their write-back is not the download's (a real body
  // writes its own card), so it ends before the timed part.
  ::sync();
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
  fs::create_directories(dir);
  sim::SimOptions o;
  // Third argument: the image size in percent of the bodies' full resolution; JPEG bytes scale with the
  // pixels. 100: the rig's own files (24 MB frontal, 9 MB side; 1.06 GB per capture). 25: 1/16 of the
  // bytes (1.5 MB / 0.56 MB), where the per-capture costs that do not scale with the bytes (the first
  // read's start, bus handoffs, the last files' fsync and verify) weigh 16 times as much.
  o.image_scale = static_cast<double>(state.range(2)) / 100;
  o.write_ms = 1;
  // The sim's cards stand in for the bodies' own storage: on the host's disk their writes, reads and
  // deletes (a GB per full-size capture) would compete with the download's durable writes, which a real
  // body's card never does. So they live in memory (tmpfs) when the host has one; the session folder
  // stays on the disk under test.
  const fs::path cards = "/dev/shm/facerig_download_bench_cards";
  if (fs::is_directory("/dev/shm")) o.card_dir = cards.string();
  o.bus_mb_per_s = bus_mb_per_s;
  sim::SimWorld world(rig, o, dir, std::make_unique<SmallPixelsSource>());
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
  fs::remove_all(cards);
}
BENCHMARK(BM_FetchCapture)
    ->ArgNames({"bus_MBps", "hang", "size_pct"})
    ->Args({10, 0, 100})
    ->Args({35, 0, 100})
    ->Args({35, 0, 50})
    ->Args({10, 0, 25})
    ->Args({35, 0, 25})
    ->Args({200, 0, 25})
    ->Args({35, 1, 25})
    ->Iterations(5)
    ->Unit(benchmark::kMillisecond)
    ->UseManualTime();

}  // namespace
}  // namespace facerig::rigd

BENCHMARK_MAIN();
