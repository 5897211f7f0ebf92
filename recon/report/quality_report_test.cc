#include "recon/report/quality_report.h"

#include <gtest/gtest.h>

#include <cmath>

#include "recon/testing/skin_template.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() { return testing::SkinTemplate(); }

// A registration that put the TU mesh exactly on the template, with the template's own landmark
// positions as the given landmarks, then one landmark per reason.
struct Case {
  Registration reg;
  Eigen::MatrixXd lms;
};

Case MakeCase(LandmarkSource source) {
  Case c;
  c.reg.tu = Tmpl().mesh;
  c.reg.landmark_source = source;
  c.lms = Tmpl().LandmarkPositions(Tmpl().mesh.V);
  const int L = static_cast<int>(c.lms.rows());
  c.reg.landmark_used.assign(L, 1);
  c.reg.landmark_ignored.assign(L, 0);
  c.reg.landmark_scan_distance_mm.assign(L, 0.0);
  c.reg.nicp.residual_mm = Eigen::VectorXd::Zero(Tmpl().num_vertices());
  c.reg.nicp.inlier.assign(Tmpl().num_vertices(), 1);
  c.lms.row(20).setConstant(std::nan(""));  // missing
  c.reg.landmark_used[20] = 0;
  c.reg.landmark_ignored[50] = 1;  // left out by policy
  c.lms.row(50) += Eigen::RowVector3d(0, 4, 0);
  c.reg.landmark_used[48] = 0;  // dropped by the robust fit
  c.lms.row(48) += Eigen::RowVector3d(25, 0, 0);
  c.reg.landmark_scan_distance_mm[8] = 3;  // in a hole of the scan
  c.lms.row(8) += Eigen::RowVector3d(0, 0, -3);
  c.lms.row(36) += Eigen::RowVector3d(0.6, 0, 0);  // within the held tolerance
  c.lms.row(30) += Eigen::RowVector3d(0, 2, 0);    // 2 mm off its vertex, no reason
  return c;
}

TEST(QualityReport, EveryLandmarkSaysWhyItsVertexIsWhereItIs) {
  Case c = MakeCase(LandmarkSource::kAnnotated);
  QualityReport r = MakeQualityReport("test", Tmpl(), c.reg, c.lms, {});
  const auto& st = r.json["landmarks"]["status"];
  ASSERT_EQ(st.size(), 68u);
  EXPECT_EQ(st[20], "missing");
  EXPECT_EQ(st[50], "ignored_by_policy");
  EXPECT_EQ(st[48], "inconsistent");
  EXPECT_EQ(st[8], "off_scan");
  EXPECT_EQ(st[36], "held");
  EXPECT_EQ(st[30], "unexplained");
  int held = 0;
  for (const auto& s : st) held += s == "held";
  EXPECT_EQ(held, 68 - 5);  // 20, 50, 48, 8 and 30 have their reasons
  EXPECT_EQ(r.json["landmarks"]["unexplained"], 1);
  EXPECT_NE(std::find(r.flags.begin(), r.flags.end(), "landmark_not_held"), r.flags.end());
  EXPECT_TRUE(r.json["landmarks"]["status_meaning"].contains("unexplained"));
  // Within the tolerance again: no flag.
  c.lms.row(30) = Tmpl().LandmarkPositions(Tmpl().mesh.V).row(30);
  QualityReport ok = MakeQualityReport("test", Tmpl(), c.reg, c.lms, {});
  EXPECT_EQ(ok.json["landmarks"]["status"][30], "held");
  EXPECT_EQ(std::find(ok.flags.begin(), ok.flags.end(), "landmark_not_held"), ok.flags.end());
}

// Detected landmarks are not a correspondence claim: a vertex 2 mm off is "faded", not a failure.
TEST(QualityReport, DetectedLandmarksFade) {
  Case c = MakeCase(LandmarkSource::kDetected);
  QualityReport r = MakeQualityReport("test", Tmpl(), c.reg, c.lms, {});
  EXPECT_EQ(r.json["landmarks"]["status"][30], "faded");
  EXPECT_EQ(r.json["landmarks"]["status"][36], "faded");
  EXPECT_EQ(r.json["landmarks"]["status"][8], "off_scan");
  EXPECT_EQ(std::find(r.flags.begin(), r.flags.end(), "landmark_not_held"), r.flags.end());
}

}  // namespace
}  // namespace facerig::recon
