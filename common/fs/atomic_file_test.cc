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

int Entries(const fs::path& dir) {
  int n = 0;
  for ([[maybe_unused]] auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

TEST_F(AtomicFileTest, StreamedPiecesAppearOnlyOnCommit) {
  fs::path p = dir_ / "s" / "photo.jpg";
  ASSERT_TRUE(AtomicWriteFile(p, "old").ok());
  std::string data(700000, '\0');
  for (size_t i = 0; i < data.size(); ++i) data[i] = static_cast<char>(i * 7 + (i >> 11));
  auto w = AtomicFileWriter::Create(p);
  ASSERT_TRUE(w.ok()) << w.error().ToString();
  for (size_t off = 0; off < data.size(); off += 262144) {
    ASSERT_TRUE(w->Append(std::string_view(data).substr(off, 262144)).ok());
    EXPECT_EQ(*ReadFile(p), "old");  // the target is untouched until the commit
  }
  EXPECT_EQ(w->bytes(), data.size());
  EXPECT_EQ(Entries(p.parent_path()), 2);  // the target and the temporary file
  ASSERT_TRUE(w->Commit().ok());
  EXPECT_EQ(*ReadFile(p), data);
  EXPECT_EQ(Entries(p.parent_path()), 1);
  EXPECT_FALSE(w->Append("x").ok());  // a committed writer is closed
}

TEST_F(AtomicFileTest, AnUncommittedStreamLeavesTheOldFileAndNoTemporary) {
  fs::path p = dir_ / "u" / "photo.jpg";
  ASSERT_TRUE(AtomicWriteFile(p, "old").ok());
  {
    auto w = AtomicFileWriter::Create(p);
    ASSERT_TRUE(w.ok());
    ASSERT_TRUE(w->Append("half a photo").ok());
  }  // destroyed without a commit
  EXPECT_EQ(*ReadFile(p), "old");
  EXPECT_EQ(Entries(p.parent_path()), 1);
  auto w = AtomicFileWriter::Create(p);
  ASSERT_TRUE(w.ok());
  ASSERT_TRUE(w->Append("bad bytes").ok());
  w->Abort();
  EXPECT_EQ(*ReadFile(p), "old");
  EXPECT_EQ(Entries(p.parent_path()), 1);
  EXPECT_FALSE(w->Commit().ok());
}

TEST_F(AtomicFileTest, MissingFileIsNotFound) {
  auto r = ReadFile(dir_ / "nope");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
}

// The read-back the downloader verifies each copy with: byte for byte over pieces of 1 MiB, the sizes
// first. A file of 3 MiB + 7 bytes crosses two piece boundaries; one byte changed in its last piece.
TEST_F(AtomicFileTest, FileEqualsComparesEveryByte) {
  std::string bytes(3 * (1 << 20) + 7, '\0');
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>((i * 2654435761u) >> 13);
  fs::path p = dir_ / "copy.jpg";
  ASSERT_TRUE(AtomicWriteFile(p, bytes).ok());
  EXPECT_EQ(*ReadFile(p), bytes);
  EXPECT_TRUE(*FileEquals(p, bytes));
  std::string other = bytes;
  other[bytes.size() - 3] ^= 1;
  EXPECT_FALSE(*FileEquals(p, other));
  other = bytes;
  other[(1 << 20) - 1] ^= 0x40;  // the last byte of the first piece
  EXPECT_FALSE(*FileEquals(p, other));
  EXPECT_FALSE(*FileEquals(p, std::string_view(bytes).substr(0, bytes.size() - 1)));
  EXPECT_FALSE(*FileEquals(p, bytes + "x"));
  ASSERT_TRUE(AtomicWriteFile(p, "").ok());
  EXPECT_TRUE(*FileEquals(p, ""));
  EXPECT_EQ(FileEquals(dir_ / "nope", "").error().code, ErrorCode::kNotFound);
}

TEST_F(AtomicFileTest, FreeBytesOfMissingPathUsesExistingParent) {
  auto r = FreeBytes(dir_ / "not" / "yet");
  ASSERT_TRUE(r.ok());
  EXPECT_GT(*r, 0u);
}

}  // namespace
}  // namespace facerig
