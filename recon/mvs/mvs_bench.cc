// Multi-view stereo speed on 2 cores' worth of threads: one PatchMatch depth map (view F14 and its 6
// sources) at 1/16, 1/8 and 1/4 of the rig's resolution, as seconds per megapixel of the face mask
// (counter s_per_fg_mp) and per megapixel of the image (s_per_mp; the goal is <= 10 s/MP per
// view); and a whole capture (68 views, fusion and meshing by colmap) at 1/16, with its peak RSS.
//   build/recon/mvs/mvs_bench [--benchmark_filter=DepthMap]
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/imgproc.hpp>

#include "common/config/config_reader.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/scene.h"
#include "recon/mvs/mvs.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

struct Capture {
  std::vector<Photo> photos;
};

// All 68 views, or only the 30 frontal ones (F14's sources are frontal).
const Capture& Rendered(double scale, bool frontal_only) {
  static std::map<std::pair<double, bool>, std::unique_ptr<Capture>> cache;
  auto& slot = cache[{scale, frontal_only}];
  if (!slot) {
    const auto& w = testing::World();
    auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
    RigSpec rig = ReadRigSpec(*r, false);
    sim::SceneOptions so{3};
    sim::Scene3d scene(w.model, sim::MakeSubject(611, 100, "", so.realism), nullptr, so);
    slot = std::make_unique<Capture>();
    sim::RenderOptions ro;
    for (const auto& c0 : sim::MakeRigCameras(rig, sim::RigTarget(w.model))) {
      if (frontal_only && c0.name[0] != 'F') continue;
      RigCamera c = c0.Scaled(scale);
      sim::Image8 img = scene.renderer().Render(c, ro);
      slot->photos.push_back(Photo{c, img.width, img.height, img.rgb});
    }
  }
  return *slot;
}

void BM_DepthMap(benchmark::State& state) {
  const double scale = 1.0 / double(state.range(0));
  const Capture& cap = Rendered(scale, true);
  // The undistorted views as RunMvs makes them (here: the photos are taken as undistorted; speed only).
  std::vector<MvsView> views;
  std::vector<RigCamera> cams;
  for (const auto& p : cap.photos) {
    MvsView v;
    v.camera = p.camera;
    v.camera.k1 = v.camera.k2 = v.camera.p1 = v.camera.p2 = v.camera.k3 = 0;
    cv::Mat rgb(p.height, p.width, CV_8UC3, const_cast<uint8_t*>(p.rgb.data())), g;
    cv::cvtColor(rgb, g, cv::COLOR_RGB2GRAY);
    g.convertTo(v.gray, CV_32F, 1.0 / 255);
    cv::threshold(g, v.mask, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
    views.push_back(v);
    cams.push_back(v.camera);
  }
  int ref = 0;
  for (int i = 0; i < int(cams.size()); ++i)
    if (cams[i].name == "F14") ref = i;
  PatchMatchOptions o;
  Eigen::Vector3d centre = ConvergencePoint(cams);
  std::vector<int> src = SelectSources(cams, ref, centre, o);
  double zc = cams[ref].ToCamera(centre).z();
  for (auto _ : state) {
    DepthEstimate e = EstimateDepth(views, ref, src, zc - o.scene_radius_mm, zc + o.scene_radius_mm, o);
    benchmark::DoNotOptimize(e.depth.data.data());
  }
  double mp = double(cams[ref].width) * cams[ref].height / 1e6;
  double fg = double(cv::countNonZero(views[ref].mask)) / 1e6;
  state.counters["image_mp"] = mp;
  state.counters["fg_mp"] = fg;
  state.counters["s_per_mp"] =
      benchmark::Counter(mp, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["s_per_fg_mp"] =
      benchmark::Counter(fg, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_DepthMap)->Arg(16)->Arg(8)->Arg(4)->Unit(benchmark::kSecond)->UseRealTime()->Iterations(1);

void BM_WholeCapture(benchmark::State& state) {
  const Capture& cap = Rendered(1.0 / 16, false);
  fs::path ws = fs::path(FACERIG_BINARY_DIR) / "test-tmp/mvs_bench_capture";
  for (auto _ : state) {
    fs::remove_all(ws);
    Mesh scan;
    auto rep = RunMvs(cap.photos, ws, {}, &scan);
    if (!rep.ok()) {
      state.SkipWithError(rep.error().ToString().c_str());
      break;
    }
    state.counters["depth_s"] = rep->depth_seconds;
    state.counters["fusion_s"] = rep->fusion_seconds;
    state.counters["mesh_s"] = rep->mesh_seconds;
    state.counters["scan_vertices"] = rep->scan_vertices;
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  state.counters["peak_rss_mb"] = double(ru.ru_maxrss) / 1024.0;
}
BENCHMARK(BM_WholeCapture)->Unit(benchmark::kSecond)->UseRealTime()->Iterations(1);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
