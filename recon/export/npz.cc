#include "recon/export/npz.h"

#include <fmt/format.h>
#include <zlib.h>

#include <cstring>

#include "common/fs/atomic_file.h"

namespace facerig::recon {

namespace {
template <typename T>
void Put(std::string* s, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  s->append(b, sizeof(T));
}
template <typename T>
std::string Bytes(const std::vector<T>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}
}  // namespace

std::string NpyBytes(const std::string& descr, const std::vector<int64_t>& shape, const std::string& data) {
  std::string sh = "(";
  for (size_t i = 0; i < shape.size(); ++i)
    sh += fmt::format("{}{}", shape[i], shape.size() == 1 ? "," : (i + 1 < shape.size() ? ", " : ""));
  sh += ")";
  std::string dict = fmt::format("{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}", descr, sh);
  const size_t pre = 10;  // magic 6 + version 2 + length 2
  size_t total = pre + dict.size() + 1;
  dict.append((64 - total % 64) % 64, ' ');
  dict.push_back('\n');
  std::string out("\x93NUMPY\x01\x00", 8);
  Put(&out, static_cast<uint16_t>(dict.size()));
  out += dict;
  out += data;
  return out;
}

void NpzWriter::Add(const std::string& name, const std::string& descr, const std::vector<int64_t>& shape,
                    std::string data) {
  entries_.push_back({name + ".npy", NpyBytes(descr, shape, data)});
}
void NpzWriter::AddF32(const std::string& n, const std::vector<int64_t>& s, const std::vector<float>& v) {
  Add(n, "<f4", s, Bytes(v));
}
void NpzWriter::AddF64(const std::string& n, const std::vector<int64_t>& s, const std::vector<double>& v) {
  Add(n, "<f8", s, Bytes(v));
}
void NpzWriter::AddI32(const std::string& n, const std::vector<int64_t>& s, const std::vector<int32_t>& v) {
  Add(n, "<i4", s, Bytes(v));
}
void NpzWriter::AddU8(const std::string& n, const std::vector<int64_t>& s, const std::vector<uint8_t>& v) {
  Add(n, "|u1", s, Bytes(v));
}

Status NpzWriter::Write(const std::filesystem::path& path) const {
  std::string zip, central;
  constexpr uint64_t kLimit = 0xFFFFFFFFull;
  for (const auto& e : entries_) {
    if (e.npy.size() >= kLimit || zip.size() + e.npy.size() + 100 >= kLimit) {
      return MakeError(
          ErrorCode::kResourceExhausted,
          fmt::format("{}: the archive would pass 4 GiB (ZIP64 is not written); lower --identity-rank", path.string()));
    }
    const uint32_t crc =
        static_cast<uint32_t>(crc32(0L, reinterpret_cast<const Bytef*>(e.npy.data()), static_cast<uInt>(e.npy.size())));
    const uint32_t offset = static_cast<uint32_t>(zip.size());
    const uint32_t size = static_cast<uint32_t>(e.npy.size());
    // Local file header.
    Put<uint32_t>(&zip, 0x04034b50);
    Put<uint16_t>(&zip, 20);    // version needed
    Put<uint16_t>(&zip, 0);     // flags
    Put<uint16_t>(&zip, 0);     // stored
    Put<uint16_t>(&zip, 0);     // time
    Put<uint16_t>(&zip, 0x21);  // date: 1980-01-01
    Put<uint32_t>(&zip, crc);
    Put<uint32_t>(&zip, size);
    Put<uint32_t>(&zip, size);
    Put<uint16_t>(&zip, static_cast<uint16_t>(e.name.size()));
    Put<uint16_t>(&zip, 0);
    zip += e.name;
    zip += e.npy;
    // Central directory record.
    Put<uint32_t>(&central, 0x02014b50);
    Put<uint16_t>(&central, 20);  // made by
    Put<uint16_t>(&central, 20);  // needed
    Put<uint16_t>(&central, 0);
    Put<uint16_t>(&central, 0);
    Put<uint16_t>(&central, 0);
    Put<uint16_t>(&central, 0x21);
    Put<uint32_t>(&central, crc);
    Put<uint32_t>(&central, size);
    Put<uint32_t>(&central, size);
    Put<uint16_t>(&central, static_cast<uint16_t>(e.name.size()));
    Put<uint16_t>(&central, 0);  // extra
    Put<uint16_t>(&central, 0);  // comment
    Put<uint16_t>(&central, 0);  // disk
    Put<uint16_t>(&central, 0);  // internal attributes
    Put<uint32_t>(&central, 0);  // external attributes
    Put<uint32_t>(&central, offset);
    central += e.name;
  }
  const uint32_t cd_offset = static_cast<uint32_t>(zip.size());
  zip += central;
  Put<uint32_t>(&zip, 0x06054b50);
  Put<uint16_t>(&zip, 0);
  Put<uint16_t>(&zip, 0);
  Put<uint16_t>(&zip, static_cast<uint16_t>(entries_.size()));
  Put<uint16_t>(&zip, static_cast<uint16_t>(entries_.size()));
  Put<uint32_t>(&zip, static_cast<uint32_t>(central.size()));
  Put<uint32_t>(&zip, cd_offset);
  Put<uint16_t>(&zip, 0);
  return AtomicWriteFile(path, zip);
}

}  // namespace facerig::recon
