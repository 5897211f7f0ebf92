// Bilinear-model speed and memory (the machine's figures go into README):
//  - AddOneSubject: `ModelStore::Update` of one subject into a 100-subject model (template topology,
//    V = 11,248, identity rank 50), rig files on disk (synthetic rigs, written once under
//    build/bench-tmp/bilinear/); the goal is <= 10 s.
//  - FullScale: a synthetic tensor at FaceScape's full scale (26,317 vertices x 3 x 52 expressions x
//    938 identities, rank 300), rows made on the fly (the tensor is never held), time and peak RSS;
//    the goal is to fit in 24 GiB.
//  - Representation: FaceScape figure 3 on simulated subjects: 60 subjects rigged from their 20 TU
//    meshes (hw_sim's true base meshes, rigs cached under build/bench-tmp/representation/), a model of
//    identity rank 50, fitted to 5 held-out subjects (neutral, smile, jaw_left) with 5, 10, 25 and 50
//    identity parameters; curve and table in build/bench-tmp/representation/.
//   build/recon/bilinear/bilinear_bench [--benchmark_filter=AddOne]
#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <sys/resource.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>

#include "common/fs/atomic_file.h"
#include "common/protocol/expression_protocol.h"
#include "recon/bilinear/model_store.h"
#include "recon/bilinear/representation.h"
#include "recon/rig/rig_io.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

double PeakRssGiB() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / (1024.0 * 1024.0);
}

// Synthetic rigs: a mean face plus 12 identity directions and per-subject noise.
std::vector<fs::path> SyntheticRigs(int n, int V) {
  const fs::path dir = fs::path(FACERIG_BINARY_DIR) / "bench-tmp" / "bilinear";
  fs::create_directories(dir);
  std::vector<fs::path> out;
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 1);
  Eigen::MatrixXd mean = Eigen::MatrixXd::NullaryExpr(V, 3, [&] { return 80 * g(rng); });
  std::vector<Eigen::MatrixXd> dirs;
  for (int k = 0; k < 12; ++k) dirs.push_back(Eigen::MatrixXd::NullaryExpr(V, 3, [&] { return 3 * g(rng); }));
  for (int s = 0; s < n; ++s) {
    const fs::path p = dir / fmt::format("s{:04d}.frrig", s);
    out.push_back(p);
    if (fs::exists(p)) continue;
    RigResult r;
    r.neutral = mean;
    for (int k = 0; k < 12; ++k) r.neutral += g(rng) * dirs[k];
    for (int i = 0; i < kRigExpressions; ++i)
      r.delta.push_back(Eigen::MatrixXd::NullaryExpr(V, 3, [&] { return 0.5 * g(rng); }));
    r.weights = r.nominal = Eigen::MatrixXd::Zero(1, kRigExpressions);
    r.expressions = {"smile"};
    r.residual_mm = {0};
    if (!WriteRigFile(p, fmt::format("B{:04d}", s), r, {}).ok()) return {};
  }
  return out;
}

void BM_AddOneSubject(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  auto rigs = SyntheticRigs(n + 1, 11248);
  ModelOptions o;
  o.identity_rank = 50;
  for (auto _ : state) {
    state.PauseTiming();
    const fs::path dir = fs::path(FACERIG_BINARY_DIR) / "bench-tmp" / "bilinear_model";
    fs::remove_all(dir);
    auto store = ModelStore::Open(dir);
    auto v = store->Rebuild(std::vector<fs::path>(rigs.begin(), rigs.begin() + n), o);
    if (!v.ok()) {
      state.SkipWithError(v.error().ToString().c_str());
      return;
    }
    state.ResumeTiming();
    auto u = store->Update({rigs[n]}, o);
    if (!u.ok()) {
      state.SkipWithError(u.error().ToString().c_str());
      return;
    }
  }
  state.counters["peak_rss_gib"] = PeakRssGiB();
}
BENCHMARK(BM_AddOneSubject)->Arg(100)->Unit(benchmark::kSecond)->Iterations(1);

// splitmix64: cheap, seeded values in [-1, 1).
inline double Hash(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  x ^= x >> 31;
  return static_cast<double>(x >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

void BM_FullScale(benchmark::State& state) {
  const int N = 938, V = 26317, K = 300;
  const int64_t M = int64_t{kModelExpressions} * 3 * V;
  auto src = FunctionSource(N, M, [](int n, int64_t first, int64_t count, double* out) {
    for (int64_t k = 0; k < count; ++k) {
      const uint64_t j = static_cast<uint64_t>(first + k);
      out[k] = 100 * Hash(j) + Hash((static_cast<uint64_t>(n) << 40) ^ j);
    }
  });
  ModelOptions o;
  o.identity_rank = K;
  for (auto _ : state) {
    auto m = BuildModel(*src, o);
    if (!m.ok()) {
      state.SkipWithError(m.error().ToString().c_str());
      return;
    }
    state.counters["explained"] = m->Explained();
  }
  state.counters["peak_rss_gib"] = PeakRssGiB();
}
BENCHMARK(BM_FullScale)->Unit(benchmark::kSecond)->Iterations(1);

// Model subjects: seeds 1800-1859, then 2060 on (the held-out subjects are 1900-1904). Arg: how many.
// Identity parameters 5-50, and 100-300 when the model has more than 300 subjects.
uint64_t ModelSeed(int n) { return n < 60 ? 1800 + n : 2000 + n; }

void BM_Representation(benchmark::State& state) {
  const int kModel = static_cast<int>(state.range(0)), kHeldOut = 5;
  const fs::path dir = fs::path(FACERIG_BINARY_DIR) / "bench-tmp" / "representation";
  const Template& t = testing::SharedTemplate();
  auto g = MakeGenericRig(t);
  std::vector<std::string> others;
  for (const auto& name : FaceScapeProtocol()) {
    if (name != "neutral") others.push_back(name);
  }
  auto nominal = ProtocolRigWeights(testing::World().expressions, others);
  std::vector<fs::path> rigs;
  for (int n = 0; n < kModel; ++n) {
    const uint64_t seed = ModelSeed(n);
    const fs::path p = dir / fmt::format("sim{:04d}.frrig", seed);
    rigs.push_back(p);
    if (fs::exists(p)) continue;
    std::vector<RigExpression> in;
    for (const auto& name : FaceScapeProtocol()) in.push_back({name, testing::MakeSimScan(seed, name, 1).base_mm});
    auto r = RigSubject(t, *g, in, *nominal);
    if (!r.ok() || !WriteRigFile(p, fmt::format("SIM{}", seed), *r, {}).ok()) {
      state.SkipWithError("rigging failed");
      return;
    }
  }
  std::vector<Eigen::MatrixXd> held_out;
  for (int n = 0; n < kHeldOut; ++n) {
    for (const char* e : {"neutral", "smile", "jaw_left"})
      held_out.push_back(testing::MakeSimScan(1900 + n, e, 1).base_mm);
  }
  const std::vector<int>& face = t.face_vertices;
  for (auto _ : state) {
    auto src = RigFileSource(rigs);
    std::vector<int> ranks = {5, 10, 25, 50};
    if (kModel > 300) ranks.insert(ranks.end(), {100, 200, 300});
    ModelOptions o;
    o.identity_rank = ranks.back();
    auto m = BuildModel(**src, o);
    if (!m.ok()) {
      state.SkipWithError(m.error().ToString().c_str());
      return;
    }
    auto curve = RepresentationPower(*m, held_out, ranks, face);
    if (!curve.ok()) {
      state.SkipWithError(curve.error().ToString().c_str());
      return;
    }
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& row : *curve) {
      state.counters[fmt::format("mean_mm_k{}", row.rank)] = row.mean_mm;
      rows.push_back({{"identity_params", row.rank},
                      {"mean_mm", row.mean_mm},
                      {"median_mm", row.median_mm},
                      {"p90_mm", row.p90_mm},
                      {"within_1mm", row.FractionWithin(1.0)}});
    }
    (void)WriteCurvePng(dir / fmt::format("representation_{}.png", kModel), *curve);
    (void)AtomicWriteFile(
        dir / fmt::format("representation_{}.json", kModel),
        nlohmann::json{{"model_subjects", kModel}, {"held_out_subjects", kHeldOut}, {"rows", rows}}.dump(1));
  }
}
BENCHMARK(BM_Representation)->Arg(60)->Arg(310)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
}  // namespace facerig::recon

BENCHMARK_MAIN();
