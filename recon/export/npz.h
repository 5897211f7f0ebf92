// numpy's .npz (what np.load reads): a ZIP archive (stored, no compression) of .npy files, one per
// array. .npy format 1.0: "\x93NUMPY", 1, 0, a little-endian uint16 header length, a Python dict
// literal {'descr': '<f4', 'fortran_order': False, 'shape': (a, b), } padded with spaces and a '\n'
// so the data starts at a multiple of 64, then the elements in C order. ZIP entries carry CRC-32
// (zlib); the archive is written atomically. Entries and the archive are limited to 4 GiB (no
// ZIP64): a larger model is refused with an error naming --identity-rank.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

class NpzWriter {
 public:
  // `descr`: numpy type string ("<f4", "<f8", "<i4", "<i8", "|u1", "|b1"); `data` holds
  // prod(shape) elements of that type, C order. An empty shape is a 0-d scalar.
  void Add(const std::string& name, const std::string& descr, const std::vector<int64_t>& shape, std::string data);
  void AddF32(const std::string& name, const std::vector<int64_t>& shape, const std::vector<float>& v);
  void AddF64(const std::string& name, const std::vector<int64_t>& shape, const std::vector<double>& v);
  void AddI32(const std::string& name, const std::vector<int64_t>& shape, const std::vector<int32_t>& v);
  void AddU8(const std::string& name, const std::vector<int64_t>& shape, const std::vector<uint8_t>& v);
  Status Write(const std::filesystem::path& path) const;

 private:
  struct Entry {
    std::string name;
    std::string npy;
  };
  std::vector<Entry> entries_;
};

// The .npy bytes of one array (header + data).
std::string NpyBytes(const std::string& descr, const std::vector<int64_t>& shape, const std::string& data);

}  // namespace facerig::recon
