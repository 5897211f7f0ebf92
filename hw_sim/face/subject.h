// Synthetic subjects: a seeded identity of the ICT model, its expressions and metadata.
//
// Identity: coefficients c_i ~ N(0, 1) for the loaded modes. Expression e with weights w_j (config
// /expressions.json) is applied with a per-subject intensity s_e = clamp(1 + 0.12 z_e + 0.06 c_(e mod 10),
// 0.6, 1.25), z_e ~ N(0, 1) seeded per (subject, e): expressions depend on identity, as the bilinear
// model needs. Base mesh (#V by 3, mm):
//   X = 10 * (neutral + sum_i c_i * identity_i + sum_j min(1, s_e * w_j) * blend_j)
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/ict/ict_model.h"

namespace facerig::sim {

struct ExpressionDef {
  std::string name;
  std::map<std::string, double> weights;  // ARKit blendshape name -> weight in [0, 1]
};

// Reads config/expressions.json; every blendshape name must be one of `model_names` (if non-empty).
Result<std::vector<ExpressionDef>> LoadExpressions(const std::filesystem::path& file,
                                                   const std::vector<std::string>& model_names = {});
const ExpressionDef* FindExpression(const std::vector<ExpressionDef>& defs, const std::string& name);

struct Subject {
  uint64_t seed = 0;
  std::string id;                      // "SIM0001"
  Eigen::VectorXd identity;            // coefficients, one per loaded mode
  std::optional<int> age;              // metadata only
  std::string gender;                  // metadata only
  Eigen::Vector3d skin_rgb{0.8, 0.6, 0.5};  // base albedo, linear RGB
  double freckle_density = 0.0;        // freckles per cm^2 of UV-mapped skin
};

Subject MakeSubject(uint64_t seed, int num_modes, const std::string& id = "");

// min(1, s_e * w_j) for expression `e` of subject `s` (empty for neutral or nullptr).
std::map<std::string, double> EffectiveWeights(const Subject& s, const ExpressionDef* e);

// The base mesh in ICT topology, #V by 3, millimetres.
Eigen::MatrixXd BaseMeshMm(const IctModel& model, const Subject& s, const ExpressionDef* e);

}  // namespace facerig::sim
