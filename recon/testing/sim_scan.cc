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
    auto e = LoadExpressions(std::filesystem::path(FACERIG_SOURCE_DIR_RECON) / "config/expressions.json",
                                  m->expression_names);
    if (!e.ok()) throw std::runtime_error(e.error().ToString());
    data = new SimWorldData{std::move(*m), std::move(*e)};
  });
  return *data;
}

const Template& SharedTemplate() {
  static std::once_flag once;
  static Template* t = nullptr;
  std::call_once(once, [] {
    auto r = LoadTemplate();
    if (!r.ok()) throw std::runtime_error(r.error().ToString());
    t = new Template(std::move(*r));
  });
  return *t;
}

SimScan MakeSimScan(uint64_t seed, const std::string& expression, int levels, uint64_t take,
                    const sim::RealismOptions& realism) {
  const SimWorldData& w = World();
  const sim::ExpressionDef* def = expression == "neutral" ? nullptr : sim::FindExpression(w.expressions, expression);
  if (expression != "neutral" && !def) throw std::runtime_error("no expression " + expression);
  sim::Subject s = sim::MakeSubject(seed, static_cast<int>(w.model.identity.size()), "", realism);
  sim::DetailField detail(w.model, s, sim::NeutralBaseMm(w.model, s));
  sim::Skin skin = sim::BuildSkin(w.model, s, def, take, levels, detail, realism);
  SimScan out;
  out.expression = expression;
  out.weights = skin.performance.weights;
  out.dense = std::move(skin.dense);
  out.scan.V = out.dense.positions;
  out.scan.F = out.dense.triangles;
  out.base_mm = skin.base.topRows(IctRegions::kSkinEnd + 1);
  out.landmarks_mm = std::move(skin.landmarks);
  return out;
}

Eigen::MatrixXd SubjectShapeMm(uint64_t seed, const std::map<std::string, double>& ict_weights, int levels,
                               const sim::RealismOptions& realism) {
  const SimWorldData& w = World();
  sim::Subject s = sim::MakeSubject(seed, static_cast<int>(w.model.identity.size()), "", realism);
  sim::DetailField detail(w.model, s, sim::NeutralBaseMm(w.model, s));
  sim::Performance p;
  p.weights = ict_weights;
  sim::Skin skin = sim::BuildSkinPerformed(w.model, s, p, levels, detail, realism);
  return skin.base.topRows(IctRegions::kSkinEnd + 1);
}

}  // namespace facerig::recon::testing
