#include "common/protocol/expression_protocol.h"

#include <algorithm>

#include "common/config/config_reader.h"

namespace facerig {

const std::vector<std::string>& FaceScapeProtocol() {
  static const std::vector<std::string> p = {
      "neutral",    "smile",       "mouth_stretch", "anger",       "jaw_left",     "jaw_right",    "jaw_forward",
      "mouth_left", "mouth_right", "dimpler",       "chin_raiser", "lip_puckerer", "lip_funneler", "sadness",
      "lip_roll",   "grin",        "cheek_blowing", "eye_closed",  "brow_raiser",  "brow_lower"};
  return p;
}

Result<std::vector<ExpressionDef>> LoadExpressions(const std::filesystem::path& file,
                                                   const std::vector<std::string>& model_names) {
  FR_ASSIGN_OR_RETURN(ConfigReader r, ConfigReader::Load(file));
  std::vector<ExpressionDef> out;
  const auto& root = *r.Root().json;
  if (!root.is_object()) return MakeError(ErrorCode::kInvalidArgument, file.string() + ": must be an object");
  const auto& protocol = FaceScapeProtocol();
  for (auto it = root.begin(); it != root.end(); ++it) {
    ExpressionDef d;
    d.name = it.key();
    ConfigReader::Node node{&it.value(), "/" + it.key()};
    if (std::find(protocol.begin(), protocol.end(), d.name) == protocol.end()) {
      r.Fail(r.Root(), d.name, "not an expression of the FaceScape protocol (common/protocol)");
      continue;
    }
    if (!it.value().is_object()) {
      r.Fail(node, "", "must be an object of blendshape weights");
      continue;
    }
    for (auto w = it.value().begin(); w != it.value().end(); ++w) {
      if (!model_names.empty() && std::find(model_names.begin(), model_names.end(), w.key()) == model_names.end()) {
        r.Fail(node, w.key(), "not a blendshape of the model");
        continue;
      }
      d.weights[w.key()] = r.Number(node, w.key(), std::nullopt, 0, 1);
    }
    out.push_back(std::move(d));
  }
  FR_RETURN_IF_ERROR(r.Finish());
  return out;
}

const ExpressionDef* FindExpression(const std::vector<ExpressionDef>& defs, const std::string& name) {
  for (const auto& d : defs) {
    if (d.name == name) return &d;
  }
  return nullptr;
}

}  // namespace facerig
