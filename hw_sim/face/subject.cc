#include "hw_sim/face/subject.h"

#include <fmt/format.h>

#include <algorithm>
#include <functional>
#include <cmath>
#include <random>


namespace facerig::sim {

Subject MakeSubject(uint64_t seed, int num_modes, const std::string& id, const RealismOptions& o) {
  Subject s;
  s.seed = seed;
  s.id = id.empty() ? fmt::format("SIM{:04d}", seed % 10000) : id;
  std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + 1);
  std::normal_distribution<double> n01(0, 1);
  s.identity.resize(num_modes);
  for (int i = 0; i < num_modes; ++i) s.identity[i] = n01(rng);
  if (o.out_of_model_shape) {
    // Student t, 6 dof: z / sqrt(chi2_6 / 6), drawn from its own stream so the N(0, 1) draws above
    // (and everything after them) stay those of the in-span generator.
    std::mt19937_64 tr(seed * 0xD1B54A32D192ED03ull + 5);
    std::chi_squared_distribution<double> chi2(6);
    for (int i = 0; i < num_modes; ++i) s.identity[i] = std::clamp(s.identity[i] / std::sqrt(chi2(tr) / 6), -4.5, 4.5);
  }
  std::uniform_int_distribution<int> age(18, 70);
  s.age = age(rng);
  s.gender = (rng() & 1) ? "female" : "male";
  // Skin tone along a light-to-dark axis with a little hue variation (linear RGB).
  std::uniform_real_distribution<double> u01(0, 1);
  double t = u01(rng);
  s.skin_rgb = Eigen::Vector3d(0.78, 0.55, 0.45) * (1 - t) + Eigen::Vector3d(0.36, 0.22, 0.15) * t;
  s.skin_rgb += Eigen::Vector3d(0.03 * n01(rng), 0.02 * n01(rng), 0.02 * n01(rng));
  s.freckle_density = u01(rng) < 0.4 ? 0.5 + 3 * u01(rng) : 0.0;
  return s;
}

std::map<std::string, double> EffectiveWeights(const Subject& s, const ExpressionDef* e) {
  std::map<std::string, double> out;
  if (!e) return out;
  uint64_t h = std::hash<std::string>{}(e->name);
  std::mt19937_64 rng(s.seed ^ (h * 0xBF58476D1CE4E5B9ull));
  std::normal_distribution<double> n01(0, 1);
  double c = s.identity.size() ? s.identity[static_cast<int>(h % std::min<size_t>(10, s.identity.size()))] : 0.0;
  double scale = std::clamp(1 + 0.12 * n01(rng) + 0.06 * c, 0.6, 1.25);
  for (const auto& [name, w] : e->weights) out[name] = std::min(1.0, w * scale);
  return out;
}

Eigen::MatrixXd BaseMeshMm(const IctModel& m, const Subject& s, const ExpressionDef* e) {
  Eigen::MatrixXd x = m.neutral;
  for (int i = 0; i < std::min<int>(static_cast<int>(s.identity.size()), static_cast<int>(m.identity.size())); ++i) {
    x += s.identity[i] * m.identity[i].cast<double>();
  }
  for (const auto& [name, w] : EffectiveWeights(s, e)) {
    auto it = m.expression.find(name);
    if (it != m.expression.end()) x += w * it->second.cast<double>();
  }
  return x * kMmPerCm;
}

}  // namespace facerig::sim
