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

TEST(Stats, Median) {
  EXPECT_EQ(Median({}), 0);
  EXPECT_EQ(Median({3, 1, 2}), 2);
  EXPECT_EQ(Median({4, 1, 3, 2}), 2.5);  // the mean of the middle two
  EXPECT_EQ(Median({7, 7, 1, 9, 7, 2}), 7);
  std::vector<double> v = {5, 9, 1, 3};
  EXPECT_EQ(MedianInPlace(&v), 4);
  EXPECT_EQ(v.size(), 4u);
}

}  // namespace
}  // namespace facerig
