#include "common/base/huge_pages.h"

#include <gtest/gtest.h>

#include <algorithm>

namespace facerig {
namespace {

TEST(HugePages, AssignHugeFillsAndReusesTheBuffer) {
  std::vector<float> v;
  const size_t n = size_t{3} << 20;  // 12 MB: advised
  AssignHuge(&v, n, 1.5f);
  ASSERT_EQ(v.size(), n);
  EXPECT_TRUE(std::all_of(v.begin(), v.end(), [](float x) { return x == 1.5f; }));
  const float* buffer = v.data();
  AssignHuge(&v, n / 2, -2.f);  // fits: same buffer, new contents
  EXPECT_EQ(v.data(), buffer);
  ASSERT_EQ(v.size(), n / 2);
  EXPECT_TRUE(std::all_of(v.begin(), v.end(), [](float x) { return x == -2.f; }));
  AssignHuge(&v, 2 * n, 0.f);  // grows
  EXPECT_EQ(v.size(), 2 * n);
  EXPECT_EQ(v.back(), 0.f);
  std::vector<char> small;
  AssignHuge(&small, 10, char{7});  // below the advice's minimum: just a vector
  EXPECT_EQ(small, std::vector<char>(10, 7));
  AdviseHugePages(nullptr, 1 << 30);  // a hint: never fails
}

}  // namespace
}  // namespace facerig
