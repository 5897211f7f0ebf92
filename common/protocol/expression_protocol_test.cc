#include "common/protocol/expression_protocol.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>

namespace facerig {
namespace {
namespace fs = std::filesystem;

fs::path Write(const std::string& name, const std::string& text) {
  fs::path p = fs::temp_directory_path() / ("protocol_test_" + std::to_string(::getpid()) + "_" + name);
  std::ofstream(p) << text;
  return p;
}

TEST(ExpressionProtocol, ConfigFileDefinesEveryProtocolExpressionOnce) {
  auto e = LoadExpressions(fs::path(FACERIG_SOURCE_DIR) / "config/expressions.json");
  ASSERT_TRUE(e.ok()) << e.error().ToString();
  ASSERT_EQ(e->size(), FaceScapeProtocol().size());
  EXPECT_EQ(FaceScapeProtocol().front(), "neutral");
  for (const std::string& name : FaceScapeProtocol()) {
    EXPECT_EQ(std::count_if(e->begin(), e->end(), [&](const ExpressionDef& d) { return d.name == name; }), 1) << name;
  }
  EXPECT_TRUE(FindExpression(*e, "neutral")->weights.empty());
  EXPECT_DOUBLE_EQ(FindExpression(*e, "jaw_left")->weights.at("jawLeft"), 0.9);
  EXPECT_EQ(FindExpression(*e, "yawn"), nullptr);
}

TEST(ExpressionProtocol, BadFilesNameLineAndField) {
  auto p =
      Write("bad.json", "{\n \"smile\": {\"mouthSmile_L\": 0.5},\n \"yawn\": {},\n \"grin\": {\"jawOpen\": 1.5}\n}\n");
  auto e = LoadExpressions(p, {"mouthSmile_L", "jawOpen"});
  ASSERT_FALSE(e.ok());
  const std::string& m = e.error().message;
  EXPECT_NE(m.find("yawn: not an expression of the FaceScape protocol"), std::string::npos) << m;
  EXPECT_NE(m.find(":4: /grin/jawOpen"), std::string::npos) << m;
  auto q = Write("unknown_shape.json", "{\"smile\": {\"mouthGrin\": 0.5}}");
  auto f = LoadExpressions(q, {"mouthSmile_L"});
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.error().message.find("/smile/mouthGrin: not a blendshape of the model"), std::string::npos)
      << f.error().message;
  fs::remove(p);
  fs::remove(q);
}

}  // namespace
}  // namespace facerig
