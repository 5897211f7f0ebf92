#include "common/fs/array_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "common/fs/atomic_file.h"

namespace facerig {
namespace {

std::filesystem::path Tmp(const std::string& name) {
  auto d = std::filesystem::temp_directory_path() / ("facerig_array_file_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d / name;
}

TEST(ArrayFile, RoundTripAndRangeReads) {
  Eigen::MatrixXd A = Eigen::MatrixXd::Random(7, 5);
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 2, 3, 4;
  ArrayFileContents c;
  c.meta = {{"what", "test"}};
  c.arrays["a"] = ToArray(A);
  c.arrays["a32"] = ToArray(A, DType::kF32);
  c.arrays["f"] = ToArrayI(F);
  const auto p = Tmp("rt.frarr");
  ASSERT_TRUE(WriteArrayFile(p, c).ok());
  auto r = ReadArrayFile(p);
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  EXPECT_EQ(r->meta["what"], "test");
  auto a = ToMatrixD(**r->Get("a"));
  ASSERT_TRUE(a.ok());
  EXPECT_EQ((*a - A).cwiseAbs().maxCoeff(), 0.0);
  auto a32 = ToMatrixD(**r->Get("a32"));
  EXPECT_LT((*a32 - A).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_EQ(*ToMatrixI(**r->Get("f")), F);
  EXPECT_FALSE(r->Get("missing").ok());
  // Row-major element ranges: row 3 of A.
  auto rd = ArrayFileReader::Open(p);
  ASSERT_TRUE(rd.ok()) << rd.error().ToString();
  std::vector<double> row(5);
  ASSERT_TRUE(rd->Read("a", 3 * 5, 5, row.data()).ok());
  for (int k = 0; k < 5; ++k) EXPECT_EQ(row[k], A(3, k));
  EXPECT_FALSE(rd->Read("a", 33, 5, row.data()).ok());  // past the end
  EXPECT_EQ((*rd->Shape("a"))[0], 7);
}

TEST(ArrayFile, CorruptionIsDetected) {
  ArrayFileContents c;
  c.arrays["a"] = ToArray(Eigen::MatrixXd(Eigen::MatrixXd::Ones(10, 10)));
  const auto p = Tmp("bad.frarr");
  ASSERT_TRUE(WriteArrayFile(p, c).ok());
  std::string data = *ReadFile(p);
  data[data.size() - 3] ^= 0x40;  // one flipped bit in the payload
  ASSERT_TRUE(AtomicWriteFile(p, data).ok());
  auto r = ReadArrayFile(p);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kCorrupt);
  ASSERT_TRUE(AtomicWriteFile(p, data.substr(0, data.size() / 2)).ok());  // truncated
  EXPECT_EQ(ReadArrayFile(p).error().code, ErrorCode::kCorrupt);
  EXPECT_EQ(ArrayFileReader::Open(p).error().code, ErrorCode::kCorrupt);
  ASSERT_TRUE(AtomicWriteFile(p, "not an array file at all").ok());
  EXPECT_EQ(ReadArrayFile(p).error().code, ErrorCode::kCorrupt);
}

}  // namespace
}  // namespace facerig
