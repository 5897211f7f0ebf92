// The rig's blendshape basis: 52 shapes (neutral + 51) on the template, the generic ones from the ICT
// FaceKit, and the nominal weights of the 20 protocol expressions over them.
//
// Basis (FaceScape: "52 blendshapes", neutral first; FaceScape publishes numbered shapes, not names,
// so the names here are ARKit's, which is what the ICT FaceKit's shapes are): index 0 is the neutral,
// indices 1..51 are ICT's 53 expression shapes in ICT's model order with two left/right pairs merged
// into ARKit's single shapes, because ARKit (and the 51 non-neutral shapes of a 52-shape rig) has one:
//   browInnerUp = browInnerUp_L + browInnerUp_R,   cheekPuff = cheekPuff_L + cheekPuff_R
// (deltas added; the merged shape takes the first of the pair's places). Every other ICT shape maps
// one to one under its own name (browDown_L, ..., noseSneer_R). ARKit's tongueOut has no ICT shape and
// no place here.
//
// Shapes: each blendshape is #V by 3 millimetres in template topology (V = 11,248); deltas
// d_i = B_i - B_0. Generic: B_0 = template neutral, d_i = 10 * (sum of ICT deltas of shape i) restricted
// to the skin.
// Protocol weights: for expression e, alpha_hat_e,i = the mean of the nominal weights
// (config/expressions.json, common/protocol) of shape i's ICT names (0 when absent), so that
// alpha_hat * (d_L + d_R) equals w_L d_L + w_R d_R whenever the protocol asks for both sides alike
// (it always does). The neutral's weights are all 0.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/protocol/expression_protocol.h"
#include "recon/template/template.h"

namespace facerig::recon {

constexpr int kRigShapes = 52;       // neutral + 51
constexpr int kRigExpressions = 51;  // the non-neutral shapes

struct RigShapeDef {
  std::string name;                    // "neutral", "browDown_L", ..., "browInnerUp", "cheekPuff", ...
  std::vector<std::string> ict_names;  // the ICT shapes summed (empty for the neutral)
};
// The 52 shapes in rig order (see above).
const std::vector<RigShapeDef>& RigShapes();
// Index of a rig shape by name, or -1.
int RigShapeIndex(const std::string& name);

struct GenericRig {
  Eigen::MatrixXd neutral;             // #V by 3 mm, the template's
  std::vector<Eigen::MatrixXd> delta;  // 51 deltas d_1..d_51, each #V by 3 mm
};
// The generic blendshapes from the template's loaded expressions (TemplateOptions::expressions).
Result<GenericRig> MakeGenericRig(const Template& tmpl);

// alpha_hat for the given expressions (rows in the order of `names`, 51 columns); every name must
// be defined in `defs`. Errors name the missing expression.
Result<Eigen::MatrixXd> ProtocolRigWeights(const std::vector<ExpressionDef>& defs,
                                           const std::vector<std::string>& names);

// Rig weights (51) from ICT blendshape weights (name -> weight): the merged shapes take the mean of
// their two sides. Unknown names are errors.
Result<Eigen::VectorXd> RigWeightsFromIct(const std::map<std::string, double>& ict_weights);

}  // namespace facerig::recon
