#include "recon/landmarks/landmark_file.h"

#include <gtest/gtest.h>

#include <fstream>

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

fs::path Dir() {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp/recon_landmarks";
  fs::create_directories(d);
  return d;
}
void Put(const fs::path& p, const std::string& s) { std::ofstream(p) << s; }

TEST(LandmarkFile, JsonRoundTripWithMissing) {
  Eigen::MatrixXd L = Eigen::MatrixXd::Random(68, 3) * 50;
  L.row(7).setConstant(std::nan(""));
  ASSERT_TRUE(WriteLandmarks(Dir() / "a.json", L).ok());
  auto r = ReadLandmarks(Dir() / "a.json");
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  EXPECT_EQ(CountPresent(*r), 67);
  EXPECT_FALSE(r->row(7).allFinite());
  EXPECT_NEAR((r->row(3) - L.row(3)).norm(), 0, 1e-9);
}

TEST(LandmarkFile, ConfidenceRoundTripAndErrors) {
  Eigen::MatrixXd L = Eigen::MatrixXd::Random(68, 3) * 50;
  L.row(7).setConstant(std::nan(""));
  Eigen::VectorXd c = (Eigen::VectorXd::Random(68).array() * 0.5 + 0.5).matrix();
  ASSERT_TRUE(WriteLandmarks(Dir() / "c.json", L, c).ok());
  auto r = ReadLandmarkSet(Dir() / "c.json");
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  ASSERT_EQ(r->confidence.size(), 68);
  EXPECT_DOUBLE_EQ(r->confidence[3], c[3]);
  EXPECT_EQ(r->confidence[7], 0.0);  // a missing landmark's
  // A file without confidences gives none (every landmark 1 in registration).
  ASSERT_TRUE(WriteLandmarks(Dir() / "n.json", L).ok());
  EXPECT_EQ(ReadLandmarkSet(Dir() / "n.json")->confidence.size(), 0);
  std::string pts, conf;
  for (int i = 0; i < 68; ++i) {
    pts += std::string(i ? "," : "") + "[1, 2, 3]";
    conf += std::string(i ? "," : "") + (i == 9 ? "1.5" : "0.5");
  }
  Put(Dir() / "bad_c.json", "{\"landmarks\": [" + pts + "], \"confidence\": [" + conf + "]}");
  auto bad = ReadLandmarkSet(Dir() / "bad_c.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("confidence 9"), std::string::npos) << bad.error().message;
  Put(Dir() / "short_c.json", "{\"landmarks\": [" + pts + "], \"confidence\": [1]}");
  EXPECT_FALSE(ReadLandmarkSet(Dir() / "short_c.json").ok());
}

TEST(LandmarkFile, JsonUnitsAndErrors) {
  std::string pts;
  for (int i = 0; i < 68; ++i) pts += std::string(i ? "," : "") + "[0.01, 0.02, " + std::to_string(i) + "]";
  Put(Dir() / "m.json", "{\"unit\": \"m\", \"landmarks\": [" + pts + "]}");
  auto r = ReadLandmarks(Dir() / "m.json");
  ASSERT_TRUE(r.ok());
  EXPECT_DOUBLE_EQ((*r)(0, 0), 10.0);
  EXPECT_DOUBLE_EQ((*r)(5, 2), 5000.0);
  Put(Dir() / "short.json", "{\"landmarks\": [[1,2,3]]}");
  auto s = ReadLandmarks(Dir() / "short.json");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("expected 68"), std::string::npos);
  Put(Dir() / "junk.json", "{not json");
  EXPECT_FALSE(ReadLandmarks(Dir() / "junk.json").ok());
  Put(Dir() / "unit.json", "{\"unit\": \"inch\", \"landmarks\": [" + pts + "]}");
  EXPECT_FALSE(ReadLandmarks(Dir() / "unit.json").ok());
  EXPECT_EQ(ReadLandmarks(Dir() / "none.json").error().code, ErrorCode::kNotFound);
  Put(Dir() / "x.txt", "1 2 3");
  EXPECT_FALSE(ReadLandmarks(Dir() / "x.txt").ok());
}

TEST(LandmarkFile, MeshLabPickedPoints) {
  std::string doc = "<!DOCTYPE PickedPoints>\n<PickedPoints>\n <DocumentData><DataFileName name=\"scan.ply\"/></DocumentData>\n";
  for (int i = 1; i <= 68; ++i) {
    doc += " <point x=\"" + std::to_string(i * 0.1) + "\" y=\"2\" z=\"-3.5e1\" active=\"" + (i == 10 ? "0" : "1") +
           "\" name=\"" + std::to_string(i) + "\"/>\n";
  }
  doc += "</PickedPoints>\n";
  Put(Dir() / "a.pp", doc);
  auto r = ReadLandmarks(Dir() / "a.pp", LengthUnit::kCentimetre);
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  EXPECT_NEAR((*r)(0, 0), 1.0, 1e-9);  // name "1" -> index 0, 0.1 cm = 1 mm
  EXPECT_NEAR((*r)(0, 2), -350, 1e-9);
  EXPECT_FALSE(r->row(9).allFinite());  // inactive
  EXPECT_EQ(CountPresent(*r), 67);
  Put(Dir() / "bad.pp", "<PickedPoints><point x=\"a\" y=\"1\" z=\"1\" name=\"0\"/></PickedPoints>");
  EXPECT_FALSE(ReadLandmarks(Dir() / "bad.pp").ok());
  Put(Dir() / "empty.pp", "<PickedPoints></PickedPoints>");
  EXPECT_FALSE(ReadLandmarks(Dir() / "empty.pp").ok());
}

}  // namespace
}  // namespace facerig::recon
