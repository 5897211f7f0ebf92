#include "recon/rig/blendshapes.h"

#include <fmt/format.h>

#include <map>

namespace facerig::recon {

const std::vector<RigShapeDef>& RigShapes() {
  static const std::vector<RigShapeDef> shapes = [] {
    // ICT's model order (vertex_indices.json "expressions"); the pairs merge at their first place.
    const std::vector<std::string> ict = {
        "browDown_L",       "browDown_R",      "browInnerUp_L",   "browInnerUp_R", "browOuterUp_L", "browOuterUp_R",
        "cheekPuff_L",      "cheekPuff_R",     "cheekSquint_L",   "cheekSquint_R", "eyeBlink_L",    "eyeBlink_R",
        "eyeLookDown_L",    "eyeLookDown_R",   "eyeLookIn_L",     "eyeLookIn_R",   "eyeLookOut_L",  "eyeLookOut_R",
        "eyeLookUp_L",      "eyeLookUp_R",     "eyeSquint_L",     "eyeSquint_R",   "eyeWide_L",     "eyeWide_R",
        "jawForward",       "jawLeft",         "jawOpen",         "jawRight",      "mouthClose",    "mouthDimple_L",
        "mouthDimple_R",    "mouthFrown_L",    "mouthFrown_R",    "mouthFunnel",   "mouthLeft",     "mouthLowerDown_L",
        "mouthLowerDown_R", "mouthPress_L",    "mouthPress_R",    "mouthPucker",   "mouthRight",    "mouthRollLower",
        "mouthRollUpper",   "mouthShrugLower", "mouthShrugUpper", "mouthSmile_L",  "mouthSmile_R",  "mouthStretch_L",
        "mouthStretch_R",   "mouthUpperUp_L",  "mouthUpperUp_R",  "noseSneer_L",   "noseSneer_R"};
    std::vector<RigShapeDef> s{{"neutral", {}}};
    for (const auto& n : ict) {
      if (n == "browInnerUp_L")
        s.push_back({"browInnerUp", {"browInnerUp_L", "browInnerUp_R"}});
      else if (n == "cheekPuff_L")
        s.push_back({"cheekPuff", {"cheekPuff_L", "cheekPuff_R"}});
      else if (n != "browInnerUp_R" && n != "cheekPuff_R")
        s.push_back({n, {n}});
    }
    return s;
  }();
  return shapes;
}

int RigShapeIndex(const std::string& name) {
  const auto& s = RigShapes();
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

Result<GenericRig> MakeGenericRig(const Template& tmpl) {
  if (!tmpl.model || tmpl.model->expression.empty()) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     "rig: the template was loaded without its expressions "
                     "(TemplateOptions::expressions)");
  }
  const int nv = tmpl.num_vertices();
  GenericRig g;
  g.neutral = tmpl.mesh.V;
  for (int i = 1; i < kRigShapes; ++i) {
    Eigen::MatrixXd d = Eigen::MatrixXd::Zero(nv, 3);
    for (const auto& n : RigShapes()[i].ict_names) {
      auto it = tmpl.model->expression.find(n);
      if (it == tmpl.model->expression.end()) {
        return MakeError(ErrorCode::kNotFound, fmt::format("rig: the ICT model has no blendshape '{}'", n));
      }
      d += kMmPerCm * it->second.topRows(nv).cast<double>();
    }
    g.delta.push_back(std::move(d));
  }
  return g;
}

Result<Eigen::VectorXd> RigWeightsFromIct(const std::map<std::string, double>& w) {
  Eigen::VectorXd a = Eigen::VectorXd::Zero(kRigExpressions);
  std::map<std::string, int> used;
  for (int i = 1; i < kRigShapes; ++i) {
    const auto& names = RigShapes()[i].ict_names;
    double sum = 0;
    for (const auto& n : names) {
      auto it = w.find(n);
      if (it != w.end()) {
        sum += it->second;
        ++used[n];
      }
    }
    a[i - 1] = sum / static_cast<double>(names.size());
  }
  for (const auto& [n, v] : w) {
    if (!used.count(n)) return MakeError(ErrorCode::kInvalidArgument, fmt::format("rig: unknown blendshape '{}'", n));
  }
  return a;
}

Result<Eigen::MatrixXd> ProtocolRigWeights(const std::vector<ExpressionDef>& defs,
                                           const std::vector<std::string>& names) {
  Eigen::MatrixXd A(static_cast<Eigen::Index>(names.size()), kRigExpressions);
  for (size_t e = 0; e < names.size(); ++e) {
    const ExpressionDef* d = FindExpression(defs, names[e]);
    if (!d) {
      if (names[e] == "neutral") {
        A.row(static_cast<Eigen::Index>(e)).setZero();
        continue;
      }
      return MakeError(ErrorCode::kNotFound,
                       fmt::format("rig: expression '{}' is not in the expressions file", names[e]));
    }
    auto a = RigWeightsFromIct(d->weights);
    if (!a.ok()) return a.error().WithContext(names[e]);
    A.row(static_cast<Eigen::Index>(e)) = a->transpose();
  }
  return A;
}

}  // namespace facerig::recon
