#include "common/config/config_reader.h"

#include <gtest/gtest.h>

namespace facerig {
namespace {

constexpr const char* kText = R"({
  // comment
  "name": "rig",
  "cameras": [
    {"serial": "A1", "offset": 3},
    {"serial": 7,
     "offset": 99}
  ],
  "typo_field": true
})";

TEST(ConfigReaderTest, ReportsEveryProblemWithLineAndPointer) {
  auto r = ConfigReader::Parse(kText, "rig.json");
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  auto root = r->Root();
  r->KnownKeys(root, {"name", "cameras"});
  EXPECT_EQ(r->String(root, "name"), "rig");
  auto cams = r->Array(root, "cameras");
  ASSERT_EQ(cams.size(), 2u);
  EXPECT_EQ(r->String(cams[0], "serial"), "A1");
  EXPECT_EQ(r->Integer(cams[0], "offset", {}, 0, 63), 3);
  r->String(cams[1], "serial");
  r->Integer(cams[1], "offset", {}, 0, 63);
  r->String(root, "missing_thing");
  Status s = r->Finish();
  ASSERT_FALSE(s.ok());
  const std::string& m = s.error().message;
  EXPECT_NE(m.find("rig.json:9: /typo_field: unknown field"), std::string::npos) << m;
  EXPECT_NE(m.find("rig.json:6: /cameras/1/serial: expected a string"), std::string::npos) << m;
  EXPECT_NE(m.find("rig.json:7: /cameras/1/offset: 99 is outside"), std::string::npos) << m;
  EXPECT_NE(m.find("/missing_thing: missing required field"), std::string::npos) << m;
  EXPECT_EQ(r->errors().size(), 4u);
}

TEST(ConfigReaderTest, SyntaxErrorNamesLineAndColumn) {
  auto r = ConfigReader::Parse("{\n  \"a\": 1,\n  \"b\": ]\n}", "bad.json");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("bad.json:3:"), std::string::npos) << r.error().message;
}

TEST(ConfigReaderTest, DefaultsAndEnums) {
  auto r = ConfigReader::Parse(R"({"backend": "usb", "x": {"y": 2.5}})", "c.json");
  ASSERT_TRUE(r.ok());
  auto root = r->Root();
  EXPECT_EQ(r->Enum(root, "backend", {"gpio", "usb", "sim"}), "usb");
  EXPECT_EQ(r->Integer(root, "absent", 5), 5);
  auto x = r->Object(root, "x");
  ASSERT_TRUE(x.has_value());
  EXPECT_DOUBLE_EQ(r->Number(*x, "y"), 2.5);
  r->Enum(root, "backend", {"gpio"});
  EXPECT_EQ(r->errors().size(), 1u);
}

}  // namespace
}  // namespace facerig
