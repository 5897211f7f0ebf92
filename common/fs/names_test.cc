#include "common/fs/names.h"

#include <gtest/gtest.h>

namespace facerig {
namespace {

TEST(NamesTest, AcceptsPlainNames) {
  EXPECT_TRUE(CheckSafeName("S0001", "subject id").ok());
  EXPECT_TRUE(CheckSafeName("mouth_stretch", "expression").ok());
}

TEST(NamesTest, RejectsTraversalAndOddCharacters) {
  for (const char* bad : {"", "..", "../etc", "a/b", "/abs", "-rf", "a b", "x.y", "é"}) {
    EXPECT_FALSE(CheckSafeName(bad, "name").ok()) << bad;
  }
  EXPECT_FALSE(CheckSafeName(std::string(65, 'a'), "name").ok());
}

}  // namespace
}  // namespace facerig
