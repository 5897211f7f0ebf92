#include "common/fs/checksum.h"

#include <gtest/gtest.h>

#include "common/fs/atomic_file.h"

namespace facerig {
namespace {

TEST(ChecksumTest, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(ChecksumTest, FileMatchesBytes) {
  auto p = std::filesystem::temp_directory_path() / "fr_checksum_test.bin";
  std::string data(300000, '\0');
  for (size_t i = 0; i < data.size(); ++i) data[i] = static_cast<char>(i * 31);
  ASSERT_TRUE(AtomicWriteFile(p, data).ok());
  EXPECT_EQ(*Sha256File(p), Sha256Hex(data));
  std::filesystem::remove(p);
}

TEST(ChecksumTest, PiecesHashLikeTheWhole) {
  std::string data(1 << 20, '\0');
  for (size_t i = 0; i < data.size(); ++i) data[i] = static_cast<char>(i * 131 + (i >> 9));
  Sha256Hasher h;
  for (size_t off = 0; off < data.size(); off += 100003) h.Update(std::string_view(data).substr(off, 100003));
  EXPECT_EQ(h.HexDigest(), Sha256Hex(data));
  Sha256Hasher abc;
  abc.Update("a");
  abc.Update("bc");
  EXPECT_EQ(abc.HexDigest(), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

}  // namespace
}  // namespace facerig
