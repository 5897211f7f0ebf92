// Numeric arrays on disk with a checksum: the rig's blendshapes (recon/rig) and the bilinear model's
// versions (recon/bilinear). Written atomically (AtomicWriteFile); read back whole or by element
// range (pread), so a model build can stream one subject's columns at a time.
//
// Layout: "FRARRAY1\n", an 8-byte little-endian header length, the header (JSON: "meta", the caller's
// object, and "arrays": [{name, dtype, shape, offset, bytes}], offsets relative to the payload), then
// the payload: each array's elements little-endian, row-major (C order, as numpy), 8-byte aligned.
// The header holds the payload's SHA-256; ReadArrayFile checks it (kCorrupt on mismatch), range
// reads check each array's size against the file instead.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig {

enum class DType { kF32, kF64, kI32 };
const char* DTypeName(DType d);  // "f4", "f8", "i4" (numpy's)
size_t DTypeSize(DType d);

struct NdArray {
  DType dtype = DType::kF64;
  std::vector<int64_t> shape;
  std::string bytes;  // little-endian, row-major
  int64_t size() const;
};

// Row-major arrays from Eigen (any storage order; element (r, c) at r * cols + c).
NdArray ToArray(const Eigen::MatrixXd& M, DType dtype = DType::kF64);
NdArray ToArrayI(const Eigen::MatrixXi& M);
NdArray ToArrayF(const Eigen::MatrixXf& M);  // f4
// Back to a #rows by #cols matrix (the array's first dimension is the rows, the rest the columns).
Result<Eigen::MatrixXd> ToMatrixD(const NdArray& a);
Result<Eigen::MatrixXi> ToMatrixI(const NdArray& a);

struct ArrayFileContents {
  nlohmann::json meta = nlohmann::json::object();
  std::map<std::string, NdArray> arrays;
  Result<const NdArray*> Get(const std::string& name) const;  // kCorrupt naming the missing array
};

Status WriteArrayFile(const std::filesystem::path& path, const ArrayFileContents& contents);
Result<ArrayFileContents> ReadArrayFile(const std::filesystem::path& path);

// Partial reads without loading the file: the header, then element ranges of one array as doubles.
class ArrayFileReader {
 public:
  static Result<ArrayFileReader> Open(const std::filesystem::path& path);
  ArrayFileReader(ArrayFileReader&&) noexcept;
  ArrayFileReader& operator=(ArrayFileReader&&) noexcept;
  ~ArrayFileReader();
  const nlohmann::json& meta() const { return meta_; }
  const std::string& payload_sha256() const { return payload_sha256_; }  // as the header states it
  Result<std::vector<int64_t>> Shape(const std::string& name) const;
  // Elements [first, first + count) of the flattened array `name`, converted to double.
  Status Read(const std::string& name, int64_t first, int64_t count, double* out) const;

 private:
  ArrayFileReader() = default;
  struct Entry {
    DType dtype;
    std::vector<int64_t> shape;
    int64_t offset = 0, bytes = 0;
  };
  std::filesystem::path path_;
  int fd_ = -1;
  int64_t payload_ = 0;
  nlohmann::json meta_;
  std::string payload_sha256_;
  std::map<std::string, Entry> entries_;
};

}  // namespace facerig
