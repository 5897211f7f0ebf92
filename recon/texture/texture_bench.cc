// Texture-map speed at 4096^2 from the 30 frontal views of the sim rig at 1/8 scale.
//   build/recon/texture/texture_bench
#include <benchmark/benchmark.h>

#include <filesystem>

#include "common/config/config_reader.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/scene.h"
#include "recon/template/template.h"
#include "recon/testing/sim_scan.h"
#include "recon/texture/texture.h"

namespace facerig::recon {
namespace {

void BM_Texture(benchmark::State& state) {
  const auto& w = testing::World();
  auto r = ConfigReader::Load(std::filesystem::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, false);
  sim::Scene3d scene(w.model, sim::MakeSubject(64, 100), nullptr, sim::SceneOptions{2});
  std::vector<Photo> photos;
  for (const auto& c : sim::MakeRigCameras(rig, sim::RigTarget(w.model))) {
    if (c.name[0] != 'F') continue;
    RigCamera s = c.Scaled(1.0 / 8);
    sim::Image8 img = scene.renderer().Render(s, {});
    photos.push_back(Photo{s, img.width, img.height, img.rgb});
  }
  TemplateOptions to;
  to.identities = 0;
  to.expressions = false;
  Mesh tu = LoadTemplate(to)->mesh;
  tu.V = scene.base_mm().topRows(tu.V.rows());
  Mesh occ{scene.dense().positions, scene.dense().triangles, {}, {}};
  TextureOptions o;
  o.size = static_cast<int>(state.range(0));
  for (auto _ : state) {
    auto t = ComputeTexture(tu, photos, o, &occ);
    if (!t.ok()) state.SkipWithError(t.error().ToString().c_str());
  }
  state.counters["photos"] = static_cast<double>(photos.size());
}
BENCHMARK(BM_Texture)->Arg(4096)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
