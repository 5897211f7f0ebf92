#include "common/rig/line_plan.h"

#include <gtest/gtest.h>

namespace facerig {
namespace {

TEST(LinePlanTest, SplitsPerChipAndAtSixtyFourLines) {
  std::vector<std::optional<GpioLine>> lines;
  for (int i = 0; i < 68; ++i) lines.push_back(GpioLine{"gpiochip1", i});  // 68 on one 128-line chip
  lines.push_back(std::nullopt);
  lines.push_back(GpioLine{"gpiochip2", 5});
  auto plans = PlanLineRequests(lines);
  ASSERT_EQ(plans.size(), 3u);
  EXPECT_EQ(plans[0].chip, "gpiochip1");
  EXPECT_EQ(plans[0].offsets.size(), 64u);
  EXPECT_EQ(plans[1].offsets.size(), 4u);
  EXPECT_EQ(plans[1].cameras.front(), 64);
  EXPECT_EQ(plans[2].chip, "gpiochip2");
  EXPECT_EQ(plans[2].cameras, std::vector<int>{69});
  size_t total = 0;
  for (auto& p : plans) {
    EXPECT_LE(p.offsets.size(), static_cast<size_t>(kGpiodBulkMaxLines));
    total += p.offsets.size();
  }
  EXPECT_EQ(total, 69u);
}

}  // namespace
}  // namespace facerig
