// Registration speed: the 11k-vertex (26k-class ICT) template against dense synthetic scans.
//   build/recon/register/register_bench
// BM_Register: wall time of the whole RegisterScan (landmarks, rigid ICP, shape model, NICP) and, as
// counters, the NICP part alone (closest points + solves), its factorisations and the scan's size.
// BM_RegisterFromFiles: issue #13's 50k-vertex case, from files: the template (ICT model with its 100
// identity modes), a 45k-vertex scan (PLY) and its landmark file read, the scan indexed, registered.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <filesystem>

#include "recon/landmarks/landmark_file.h"
#include "recon/mesh/mesh.h"
#include "recon/register/register.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() {
  static Template* t = new Template(std::move(*LoadTemplate()));
  return *t;
}

void BM_Register(benchmark::State& state) {
  const int levels = static_cast<int>(state.range(0));
  const int modes = static_cast<int>(state.range(1));
  auto s = testing::MakeSimScan(61, "neutral", levels);
  SurfaceIndex index(s.scan.V, s.scan.F);
  RegisterOptions o;
  o.model.modes = modes;
  double nicp = 0;
  int solves = 0, factorizations = 0;
  for (auto _ : state) {
    auto r = RegisterScan(Tmpl(), index, s.landmarks_mm, o);
    if (!r.ok()) state.SkipWithError(r.error().ToString().c_str());
    nicp = r->nicp.seconds_closest + r->nicp.seconds_solve;
    solves = r->nicp.steps;
    factorizations = r->nicp.factorizations;
  }
  state.counters["scan_triangles"] = static_cast<double>(s.scan.F.rows());
  state.counters["nicp_s"] = nicp;
  state.counters["nicp_solves"] = solves;
  state.counters["nicp_factorizations"] = factorizations;
}

void BM_RegisterFromFiles(benchmark::State& state) {
  namespace fs = std::filesystem;
  auto s = testing::MakeSimScan(63, "neutral", 1);
  const fs::path dir = fs::temp_directory_path() / "facerig_register_bench";
  fs::create_directories(dir);
  if (!WriteMesh(dir / "scan.ply", s.scan).ok() || !WriteLandmarks(dir / "scan_landmarks.json", s.landmarks_mm).ok()) {
    state.SkipWithError("cannot write the scan");
    return;
  }
  RegisterOptions o;
  o.landmark_source = LandmarkSource::kAnnotated;
  Registration r;
  double load = 0, template_s = 0, scan_s = 0, register_s = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    auto since = [&t0] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
    auto tmpl = LoadTemplate();
    template_s = since();
    auto scan = ReadMesh(dir / "scan.ply");
    auto lm = ReadLandmarks(dir / "scan_landmarks.json");
    scan_s = since() - template_s;
    if (!tmpl.ok() || !scan.ok() || !lm.ok()) {
      const Error& e = !tmpl.ok() ? tmpl.error() : !scan.ok() ? scan.error() : lm.error();
      state.SkipWithError(e.ToString().c_str());
      break;
    }
    SurfaceIndex index(scan->V, scan->F);
    load = since();
    auto reg = RegisterScan(*tmpl, index, *lm, o);
    register_s = since() - load;
    if (!reg.ok()) state.SkipWithError(reg.error().ToString().c_str());
    if (reg.ok()) r = std::move(*reg);
    std::fprintf(stderr, "BM_RegisterFromFiles iteration: load %.3f s, register %.3f s\n", load, register_s);
  }
  state.counters["scan_vertices"] = static_cast<double>(s.scan.V.rows());
  state.counters["load_s"] = load;  // template + scan files + the scan's index
  state.counters["template_s"] = template_s;
  state.counters["scan_read_s"] = scan_s;
  state.counters["register_s"] = register_s;  // RegisterScan: the stages below
  state.counters["landmarks_s"] = r.seconds.landmarks;
  state.counters["model_s"] = r.seconds.model;
  state.counters["rigid_s"] = r.seconds.rigid;
  state.counters["nicp_s"] = r.seconds.nicp;
  state.counters["nicp_factorizations"] = r.nicp.factorizations;
  state.counters["nicp_setup_s"] = r.nicp.seconds_setup;
  state.counters["nicp_closest_s"] = r.nicp.seconds_closest;
  state.counters["nicp_assemble_s"] = r.nicp.seconds_assemble;
  state.counters["nicp_cg_s"] = r.nicp.seconds_cg;
  state.counters["nicp_factor_s"] = r.nicp.seconds_factor;
  state.counters["graph_nodes"] = r.nicp.graph_nodes;
  fs::remove_all(dir);
}
BENCHMARK(BM_RegisterFromFiles)->Unit(benchmark::kSecond)->Iterations(3)->UseRealTime();
// levels 3: 1.4 M triangles; 4: 5.7 M (the >= 2 M class); modes 100 (default) and 20 (NICP does more).
BENCHMARK(BM_Register)
    ->Args({3, 100})
    ->Args({4, 100})
    ->Args({4, 20})
    ->Unit(benchmark::kSecond)
    ->Iterations(1)
    ->UseRealTime();

void BM_SurfaceIndexBuild(benchmark::State& state) {
  auto s = testing::MakeSimScan(62, "neutral", static_cast<int>(state.range(0)));
  for (auto _ : state) {
    SurfaceIndex index(s.scan.V, s.scan.F);
    benchmark::DoNotOptimize(&index);
  }
  state.counters["scan_triangles"] = static_cast<double>(s.scan.F.rows());
}
BENCHMARK(BM_SurfaceIndexBuild)->Arg(4)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
