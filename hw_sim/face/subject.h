// Synthetic subjects: a seeded identity of the ICT model, its expressions and metadata.
//
// Identity: coefficients c_i for the loaded modes (heavy-tailed, see MakeSubject), plus what the modes
// cannot express (anatomy.h). Expression e with weights w_j (config
// /expressions.json) is applied with a per-subject intensity s_e = clamp(1 + 0.12 z_e + 0.06 c_(e mod 10),
// 0.6, 1.25), z_e ~ N(0, 1) seeded per (subject, e): expressions depend on identity, as the bilinear
// model needs. Base mesh (#V by 3, mm):
//   X = 10 * (neutral + sum_i c_i * identity_i + sum_j min(1, s_e * w_j) * blend_j)   (BaseMeshMm)
// What a take really shows adds hw_sim/face/anatomy.h's shape, performance and pose (skin.h).
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/ict/ict_model.h"
#include "common/protocol/expression_protocol.h"

namespace facerig::sim {

// The protocol's vocabulary (names, order, nominal weights) is common/protocol's; how a subject
// performs an expression is hw_sim's own (EffectiveWeights, performance.h).
using ::facerig::ExpressionDef;
using ::facerig::FindExpression;
using ::facerig::LoadExpressions;

// What of hw_sim/face/anatomy.h a subject gets.
struct RealismOptions {
  bool out_of_model_shape = true;  // heavy-tailed coefficients, displacement field D, soft tissue
  bool performance = true;         // per-take weights, unrequested activations, asymmetry, correctives
  bool head_pose = true;           // per-take rigid pose
  // The fully in-span generator of earlier versions (c ~ N(0, 1), exact additive expressions, template
  // frame): only for tests of fitting machinery, never for figures about the product.
  static RealismOptions InSpan() { return {false, false, false}; }
};

struct Subject {
  uint64_t seed = 0;
  std::string id;                      // "SIM0001"
  Eigen::VectorXd identity;            // coefficients, one per loaded mode
  std::optional<int> age;              // metadata only
  std::string gender;                  // metadata only
  Eigen::Vector3d skin_rgb{0.8, 0.6, 0.5};  // base albedo, linear RGB
  double freckle_density = 0.0;        // freckles per cm^2 of UV-mapped skin
};

// Identity coefficients: Student t with 6 dof (heavy tails, |c| <= 4.5) when options.out_of_model_shape,
// else N(0, 1) (the in-span generator).
Subject MakeSubject(uint64_t seed, int num_modes, const std::string& id = "", const RealismOptions& options = {});

// min(1, s_e * w_j) for expression `e` of subject `s` (empty for neutral or nullptr).
std::map<std::string, double> EffectiveWeights(const Subject& s, const ExpressionDef* e);

// The base mesh in ICT topology, #V by 3, millimetres.
Eigen::MatrixXd BaseMeshMm(const IctModel& model, const Subject& s, const ExpressionDef* e);

}  // namespace facerig::sim
