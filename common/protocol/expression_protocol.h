// The capture protocol's vocabulary, shared by rigd (what the operator asks for), hw_sim (what the
// simulated subject is told to do) and recon (the prior of the expression fit): the 20 FaceScape
// expressions in capture order, and for each the nominal weights over the ICT FaceKit's 53 ARKit-style
// blendshapes that describe it (config/expressions.json).
//
// Nominal means what is asked for, not what a face does: how a simulated subject actually performs an
// expression (its own blendshape variants, per-take perturbation, unrequested activations, asymmetry)
// is hw_sim's private model (hw_sim/face/performance.h) and nothing outside hw_sim may read it.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig {

// The 20 FaceScape expressions, in capture order ("neutral" first).
const std::vector<std::string>& FaceScapeProtocol();

struct ExpressionDef {
  std::string name;                       // one of FaceScapeProtocol()
  std::map<std::string, double> weights;  // ARKit blendshape name -> nominal weight in [0, 1]
};

// Reads an expressions file (config/expressions.json): an object of expression name -> object of
// blendshape weights in [0, 1]. Every name must be a protocol expression, every blendshape one of
// `model_names` (if non-empty). Errors name file, line and field.
Result<std::vector<ExpressionDef>> LoadExpressions(const std::filesystem::path& file,
                                                   const std::vector<std::string>& model_names = {});
const ExpressionDef* FindExpression(const std::vector<ExpressionDef>& defs, const std::string& name);

}  // namespace facerig
