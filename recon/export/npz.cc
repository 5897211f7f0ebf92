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

namespace {
uint32_t Crc32(const std::string& data) {
  uLong crc = crc32(0L, Z_NULL, 0);
  for (size_t off = 0; off < data.size();) {
    const size_t n = std::min<size_t>(data.size() - off, 1u << 30);
    crc = crc32(crc, reinterpret_cast<const Bytef*>(data.data() + off), static_cast<uInt>(n));
    off += n;
  }
  return static_cast<uint32_t>(crc);
}
}  // namespace

Status NpzWriter::Write(const std::filesystem::path& path) const {
  constexpr uint64_t k32 = 0xFFFFFFFFull;
  // Every header goes into its own string, the entries' bytes are written from where they are.
  std::vector<std::string> headers(entries_.size());
  std::string central, tail;
  uint64_t offset = 0;
  bool any64 = force_zip64_;
  for (size_t i = 0; i < entries_.size(); ++i) {
    const Entry& e = entries_[i];
    const uint32_t crc = Crc32(e.npy);
    const uint64_t size = e.npy.size();
    const bool big = force_zip64_ || size >= k32;       // sizes in the ZIP64 extra field
    const bool far = force_zip64_ || offset >= k32;     // offset in the ZIP64 extra field
    any64 |= big || far;
    const uint16_t needed = big || far ? 45 : 20;
    std::string& zip = headers[i];
    // Local file header; with ZIP64 both sizes are 0xFFFFFFFF and the extra field (id 1) holds them.
    Put<uint32_t>(&zip, 0x04034b50);
    Put<uint16_t>(&zip, needed);
    Put<uint16_t>(&zip, 0);     // flags
    Put<uint16_t>(&zip, 0);     // stored
    Put<uint16_t>(&zip, 0);     // time
    Put<uint16_t>(&zip, 0x21);  // date: 1980-01-01
    Put<uint32_t>(&zip, crc);
    Put<uint32_t>(&zip, big ? static_cast<uint32_t>(k32) : static_cast<uint32_t>(size));
    Put<uint32_t>(&zip, big ? static_cast<uint32_t>(k32) : static_cast<uint32_t>(size));
    Put<uint16_t>(&zip, static_cast<uint16_t>(e.name.size()));
    Put<uint16_t>(&zip, big ? 20 : 0);
    zip += e.name;
    if (big) {
      Put<uint16_t>(&zip, 0x0001);
      Put<uint16_t>(&zip, 16);
      Put<uint64_t>(&zip, size);
      Put<uint64_t>(&zip, size);
    }
    // Central directory record: the extra field holds, in this order, the sizes and the offset that
    // are 0xFFFFFFFF in the record.
    std::string extra;
    if (big) {
      Put<uint64_t>(&extra, size);
      Put<uint64_t>(&extra, size);
    }
    if (far) Put<uint64_t>(&extra, offset);
    Put<uint32_t>(&central, 0x02014b50);
    Put<uint16_t>(&central, needed);  // made by
    Put<uint16_t>(&central, needed);  // needed
    Put<uint16_t>(&central, 0);
    Put<uint16_t>(&central, 0);
    Put<uint16_t>(&central, 0);
    Put<uint16_t>(&central, 0x21);
    Put<uint32_t>(&central, crc);
    Put<uint32_t>(&central, big ? static_cast<uint32_t>(k32) : static_cast<uint32_t>(size));
    Put<uint32_t>(&central, big ? static_cast<uint32_t>(k32) : static_cast<uint32_t>(size));
    Put<uint16_t>(&central, static_cast<uint16_t>(e.name.size()));
    Put<uint16_t>(&central, static_cast<uint16_t>(extra.empty() ? 0 : extra.size() + 4));
    Put<uint16_t>(&central, 0);  // comment
    Put<uint16_t>(&central, 0);  // disk
    Put<uint16_t>(&central, 0);  // internal attributes
    Put<uint32_t>(&central, 0);  // external attributes
    Put<uint32_t>(&central, far ? static_cast<uint32_t>(k32) : static_cast<uint32_t>(offset));
    central += e.name;
    if (!extra.empty()) {
      Put<uint16_t>(&central, 0x0001);
      Put<uint16_t>(&central, static_cast<uint16_t>(extra.size()));
      central += extra;
    }
    offset += zip.size() + size;
  }
  const uint64_t cd_offset = offset, cd_size = central.size(), n = entries_.size();
  any64 |= cd_offset >= k32 || n >= 0xFFFF;
  if (any64) {
    // ZIP64 end of central directory record and its locator.
    const uint64_t eocd64 = cd_offset + cd_size;
    Put<uint32_t>(&tail, 0x06064b50);
    Put<uint64_t>(&tail, 44);  // size of the rest of this record
    Put<uint16_t>(&tail, 45);
    Put<uint16_t>(&tail, 45);
    Put<uint32_t>(&tail, 0);  // this disk
    Put<uint32_t>(&tail, 0);  // disk of the central directory
    Put<uint64_t>(&tail, n);
    Put<uint64_t>(&tail, n);
    Put<uint64_t>(&tail, cd_size);
    Put<uint64_t>(&tail, cd_offset);
    Put<uint32_t>(&tail, 0x07064b50);
    Put<uint32_t>(&tail, 0);
    Put<uint64_t>(&tail, eocd64);
    Put<uint32_t>(&tail, 1);  // disks
  }
  Put<uint32_t>(&tail, 0x06054b50);
  Put<uint16_t>(&tail, 0);
  Put<uint16_t>(&tail, 0);
  Put<uint16_t>(&tail, any64 ? 0xFFFF : static_cast<uint16_t>(n));
  Put<uint16_t>(&tail, any64 ? 0xFFFF : static_cast<uint16_t>(n));
  Put<uint32_t>(&tail, any64 ? static_cast<uint32_t>(k32) : static_cast<uint32_t>(cd_size));
  Put<uint32_t>(&tail, any64 ? static_cast<uint32_t>(k32) : static_cast<uint32_t>(cd_offset));
  Put<uint16_t>(&tail, 0);
  std::vector<std::string_view> parts;
  for (size_t i = 0; i < entries_.size(); ++i) {
    parts.push_back(headers[i]);
    parts.push_back(entries_[i].npy);
  }
  parts.push_back(central);
  parts.push_back(tail);
  return AtomicWriteFileParts(path, parts);
}

}  // namespace facerig::recon
