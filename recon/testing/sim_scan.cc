#include "recon/testing/sim_scan.h"

#include <filesystem>
#include <mutex>
#include <stdexcept>

namespace facerig::recon::testing {

const SimWorldData& World() {
  static std::once_flag once;
  static SimWorldData* data = nullptr;
  std::call_once(once, [] {
    auto m = LoadIctModel(DefaultIctDir());
    if (!m.ok()) throw std::runtime_error(m.error().ToString());
    auto e = sim::LoadExpressions(std::filesystem::path(FACERIG_SOURCE_DIR_RECON) / "config/expressions.json",
                                  m->expression_names);
    if (!e.ok()) throw std::runtime_error(e.error().ToString());
    data = new SimWorldData{std::move(*m), std::move(*e)};
  });
  return *data;
}

SimScan MakeSimScan(uint64_t seed, const std::string& expression, int levels) {
  const SimWorldData& w = World();
  const sim::ExpressionDef* def = expression == "neutral" ? nullptr : sim::FindExpression(w.expressions, expression);
  if (expression != "neutral" && !def) throw std::runtime_error("no expression " + expression);
  sim::Subject s = sim::MakeSubject(seed, static_cast<int>(w.model.identity.size()));
  auto weights = sim::EffectiveWeights(s, def);
  Eigen::MatrixXd base = sim::BaseMeshMm(w.model, s, def);
  Eigen::MatrixXd neutral = def ? sim::BaseMeshMm(w.model, s, nullptr) : base;
  sim::DetailField detail(w.model, s, neutral);
  SimScan out;
  out.expression = expression;
  out.dense = sim::Subdivide(w.model, base, w.model.TrianglesInRange(0, IctRegions::kSkinEnd), levels);
  sim::Displace(&out.dense, detail, weights);
  out.scan.V = out.dense.positions;
  out.scan.F = out.dense.triangles;
  out.base_mm = base.topRows(IctRegions::kSkinEnd + 1);
  for (int v = 0; v <= IctRegions::kSkinEnd; ++v) {  // on the smooth (Loop) skin, as Scene3d
    if (out.dense.from_model[v] >= 0) out.base_mm.row(v) = out.dense.base.row(out.dense.from_model[v]);
  }
  out.landmarks_mm.resize(68, 3);
  for (int i = 0; i < 68; ++i) {
    int d = out.dense.from_model[w.model.landmarks[i]];
    out.landmarks_mm.row(i) = d >= 0 ? out.dense.positions.row(d) : base.row(w.model.landmarks[i]);
  }
  return out;
}

}  // namespace facerig::recon::testing
