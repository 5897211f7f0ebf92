// numpy's .npz (what np.load reads): a ZIP archive (stored, no compression) of .npy files, one per
// array. .npy format 1.0: "\x93NUMPY", 1, 0, a little-endian uint16 header length, a Python dict
// literal {'descr': '<f4', 'fortran_order': False, 'shape': (a, b), } padded with spaces and a '\n'
// so the data starts at a multiple of 64, then the elements in C order. ZIP entries carry CRC-32
// (zlib); the archive is written atomically, straight from the entries (no copy of the archive in
// memory). An entry of 4 GiB or more, or one that starts past 4 GiB, gets ZIP64 sizes and offsets
// (APPNOTE 4.5.3: extra field id 1), and the archive a ZIP64 end of central directory record and
// locator, which numpy's zipfile reads.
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
  // Writes ZIP64 records for every entry whatever its size (tests of the ZIP64 path on small data).
  void ForceZip64(bool on) { force_zip64_ = on; }

 private:
  struct Entry {
    std::string name;
    std::string npy;
  };
  std::vector<Entry> entries_;
  bool force_zip64_ = false;
};

// The .npy bytes of one array (header + data).
std::string NpyBytes(const std::string& descr, const std::vector<int64_t>& shape, const std::string& data);

}  // namespace facerig::recon
