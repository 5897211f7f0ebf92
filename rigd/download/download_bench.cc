// Download pipeline throughput against the configured USB bandwidth: 68 sim bodies on 8 buses, one
// exposure each, then Downloader::FetchCapture (bus slots, JPEG check, atomic write + fsync, sha256,
// read-back verify, card delete). Reports MB/s and the ratio to the rig's aggregate bus bandwidth.
//   build/rigd/download/download_bench
#include <benchmark/benchmark.h>

#include <filesystem>
#include <map>
#include <set>

#include "common/fs/atomic_file.h"
#include "rigd/download/downloader.h"
#include "rigd/sim/sim_backend.h"
#include "rigd/usb/port_control.h"
#include "rigd/usb/recovery.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

void BM_FetchCapture(benchmark::State& state) {
  const double bus_mb_per_s = static_cast<double>(state.range(0));
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, true);
  fs::path dir = fs::temp_directory_path() / "facerig_download_bench";
  fs::remove_all(dir);
  sim::SimOptions o;
  o.image_scale = 0.25;  // 6 MB frontal, 2.25 MB side files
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
  DownloadOptions dopt;
  Downloader d(dopt, 1, store.get(), ptrs, [dir](const fs::path&) { return FreeBytes(dir); },
               nullptr);
  // Second argument 1: one body (F00) hangs before each capture's download and a USB reset cures it:
  // capture-to-verified with the recovery ladder at its default timings.
  const bool recovering = state.range(1) != 0;
  auto ports = MakeSimPortControl(&world);
  RecoveryLadder ladder(ports.get(), UsbRecoveryOptions{}, nullptr);
  if (recovering) d.SetRecovery(&ladder);
  std::set<std::string> buses;
  std::map<int, double> bus_mb;  // one capture's bytes per bus
  for (const auto& c : rig.cameras) {
    buses.insert(std::to_string(c.usb_bus));
    bus_mb[c.usb_bus] += rig.ModelOf(c).jpeg_mb * o.image_scale * o.image_scale;
  }
  double busiest_mb = 0;
  for (const auto& [b, mb] : bus_mb) busiest_mb = std::max(busiest_mb, mb);
  int n = 0;
  uint64_t bytes0 = 0;
  for (auto _ : state) {
    state.PauseTiming();
    CaptureRow row;
    row.kind = "calibration";
    row.trigger_id = "B" + std::to_string(n++);
    row.status = CaptureStatus::kDownloading;
    row.wall_time = "x";
    row.folder = (dir / "out" / row.trigger_id).string();
    std::vector<ImageRow> imgs(rig.cameras.size());
    for (size_t i = 0; i < imgs.size(); ++i) {
      imgs[i].camera_index = static_cast<int>(i);
      imgs[i].serial = rig.cameras[i].serial;
      imgs[i].position = rig.cameras[i].position;
    }
    row.id = *store->CreateCapture(row, imgs);
    auto rows = *store->ImagesOf(row.id);
    MonoNs now = NowMono();
    for (size_t i = 0; i < rig.cameras.size(); ++i) world.Release(static_cast<int>(i), now);
    // Exposures, image generation and card writes are not the pipeline: wait until every card has its file.
    for (size_t i = 0; i < rig.cameras.size(); ++i) {
      while (world.ListFiles(static_cast<int>(i))->empty()) SleepUntilMono(NowMono() + MsToNs(10));
    }
    bytes0 = d.bytes_written();
    if (recovering) {
      sim::Fault hang{sim::FaultKind::kHang, rig.cameras[0].serial};
      hang.cure = sim::Cure::kReset;
      (void)world.Inject(hang);
    }
    state.ResumeTiming();
    DownloadResult res = d.FetchCapture(row, rows, NowMono() + MsToNs(5000));
    state.PauseTiming();
    if (res.verified != static_cast<int>(rows.size())) state.SkipWithError("not every image verified");
    state.SetBytesProcessed(state.bytes_processed() + static_cast<int64_t>(d.bytes_written() - bytes0));
    fs::remove_all(row.folder);
    state.ResumeTiming();
  }
  double aggregate = bus_mb_per_s * static_cast<double>(buses.size());
  state.counters["bus_aggregate_MBps"] = aggregate;
  state.counters["MBps"] = benchmark::Counter(static_cast<double>(state.bytes_processed()) / 1e6,
                                              benchmark::Counter::kIsRate);
  // The rig's cameras do not load the 8 buses equally (8.8 MB on the busiest, 7.3 on the lightest per
  // capture here): no pipeline beats the busiest bus's transfer time, which caps the aggregate ratio
  // at 94 %. This is the fraction of that bound reached (1 = the bus is the only cost).
  state.counters["of_busiest_bus_bound"] =
      benchmark::Counter(busiest_mb / bus_mb_per_s * static_cast<double>(state.iterations()),
                         benchmark::Counter::kIsRate);
  fs::remove_all(dir);
}
BENCHMARK(BM_FetchCapture)
    ->Args({10, 0})
    ->Args({35, 0})
    ->Args({200, 0})
    ->Args({35, 1})
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace facerig::rigd

BENCHMARK_MAIN();
