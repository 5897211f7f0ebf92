#include "common/base/stats.h"

#include <gtest/gtest.h>

namespace facerig {
namespace {

TEST(Stats, UpperMedian) {
  EXPECT_EQ(UpperMedian({}), 0);
  EXPECT_EQ(UpperMedian({3, 1, 2}), 2);
  EXPECT_EQ(UpperMedian({4, 1, 3, 2}), 3);  // the larger middle value, not their mean
  std::vector<double> v = {5, 9, 1};
  EXPECT_EQ(UpperMedianInPlace(&v), 5);
  EXPECT_EQ(v.size(), 3u);
}

}  // namespace
}  // namespace facerig
