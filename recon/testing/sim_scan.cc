#include "recon/testing/sim_scan.h"

#include <cstdlib>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <stdexcept>

#include "common/image/srgb.h"

namespace facerig::recon::testing {

std::filesystem::path LandmarkModelPath() {
  if (const char* e = std::getenv("FACERIG_LANDMARK_MODEL")) return e;
  return std::filesystem::path(FACERIG_BINARY_DIR_RECON) / "landmark_model/model.dat";
}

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

TrueAlbedo::TrueAlbedo(uint64_t seed)
    : subject_(sim::MakeSubject(seed, static_cast<int>(World().model.identity.size()))),
      detail_(World().model, subject_, sim::NeutralBaseMm(World().model, subject_)),
      albedo_(World().model, subject_, detail_) {}

Eigen::Vector3d TrueAlbedo::Srgb(double u, double v, double footprint_mm) const {
  const Eigen::Vector3d a = albedo_.At(u, v, footprint_mm);
  return Eigen::Vector3d(255 * LinearToSrgb(a.x()), 255 * LinearToSrgb(a.y()), 255 * LinearToSrgb(a.z()));
}

std::vector<uint8_t> TrueAlbedo::Texture(int size, double footprint_mm) const {
  std::vector<uint8_t> rgb(static_cast<size_t>(size) * size * 3);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const Eigen::Vector3d c = Srgb((x + 0.5) / size, 1 - (y + 0.5) / size, footprint_mm);
      for (int k = 0; k < 3; ++k) {
        rgb[(static_cast<size_t>(y) * size + x) * 3 + k] =
            static_cast<uint8_t>(std::clamp(std::lround(c[k]), 0L, 255L));
      }
    }
  }
  return rgb;
}

}  // namespace facerig::recon::testing
