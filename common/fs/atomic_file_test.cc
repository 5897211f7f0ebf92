#include "common/fs/atomic_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

namespace facerig {
namespace {
namespace fs = std::filesystem;

class AtomicFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("fr_atomic_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(AtomicFileTest, WritesCreatesFoldersAndReplaces) {
  fs::path p = dir_ / "a" / "b" / "file.bin";
  ASSERT_TRUE(AtomicWriteFile(p, "first").ok());
  EXPECT_EQ(*ReadFile(p), "first");
  ASSERT_TRUE(AtomicWriteFile(p, std::string(100000, 'x')).ok());
  EXPECT_EQ(ReadFile(p)->size(), 100000u);
  // No temporary files are left behind.
  int n = 0;
  for ([[maybe_unused]] auto& e : fs::directory_iterator(p.parent_path())) ++n;
  EXPECT_EQ(n, 1);
}

TEST_F(AtomicFileTest, MissingFileIsNotFound) {
  auto r = ReadFile(dir_ / "nope");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
}

TEST_F(AtomicFileTest, FreeBytesOfMissingPathUsesExistingParent) {
  auto r = FreeBytes(dir_ / "not" / "yet");
  ASSERT_TRUE(r.ok());
  EXPECT_GT(*r, 0u);
}

}  // namespace
}  // namespace facerig
