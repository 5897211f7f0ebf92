#include "recon/scan/despike.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "recon/scan/degrade.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

// A clean scan keeps every triangle, at the coarse ICT density (2-5 mm edges, ears and nostrils) as
// at test density, with the skin detail (pores, folds) on it.
TEST(Despike, CleanScansKeepEverything) {
  for (int levels : {0, 2}) {
    auto s = testing::MakeSimScan(51, "smile", levels);
    auto r = RemoveSpikes(s.scan);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    EXPECT_EQ(r->spikes.size(), 0u) << "levels " << levels;
    EXPECT_EQ(r->mesh.F.rows(), s.scan.F.rows());
  }
}

// The degraded scan's spike outliers (2-10 mm along the normal) are found against its noise (sd
// 0.05 mm): nearly all of them, and almost nothing else.
TEST(Despike, FindsTheOutliersOfADegradedScan) {
  auto s = testing::MakeSimScan(52, "neutral", 2);
  std::vector<int> outliers;
  Mesh raw = Degrade(s.scan, TypicalDefects(s.landmarks_mm, 52), nullptr, &outliers);
  ASSERT_GT(outliers.size(), 100u);
  auto r = RemoveSpikes(raw);
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  const std::set<int> truth(outliers.begin(), outliers.end());
  int hit = 0, wrong = 0;
  for (int v : r->spikes) (truth.count(v) ? hit : wrong) += 1;
  std::printf("%zu outliers: %d found, %d other vertices flagged of %ld; %d triangles removed\n",
              truth.size(), hit, wrong, static_cast<long>(raw.V.rows()), r->triangles_removed);
  EXPECT_GE(hit, 0.95 * truth.size());
  EXPECT_LE(wrong, 0.001 * raw.V.rows());
  EXPECT_GT(r->triangles_removed, 0);
  EXPECT_LT(r->mesh.F.rows(), raw.F.rows());
}

TEST(Despike, BadInput) {
  Mesh empty;
  EXPECT_FALSE(RemoveSpikes(empty).ok());
  auto s = testing::MakeSimScan(53, "neutral", 0);
  DespikeOptions o;
  o.min_offset_mm = 0;
  auto r = RemoveSpikes(s.scan, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("despike"), std::string::npos);
}

}  // namespace
}  // namespace facerig::recon
