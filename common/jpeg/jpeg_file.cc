#include "common/jpeg/jpeg_file.h"

#include <fmt/format.h>

#include <vector>

namespace facerig {
namespace {

uint16_t Be16(const unsigned char* p) { return static_cast<uint16_t>((p[0] << 8) | p[1]); }

struct TiffReader {
  std::string_view d;
  bool le = true;
  bool ok(size_t off, size_t n) const { return off <= d.size() && n <= d.size() - off; }
  uint16_t U16(size_t off) const {
    auto p = reinterpret_cast<const unsigned char*>(d.data()) + off;
    return le ? static_cast<uint16_t>(p[0] | (p[1] << 8)) : static_cast<uint16_t>((p[0] << 8) | p[1]);
  }
  uint32_t U32(size_t off) const {
    auto p = reinterpret_cast<const unsigned char*>(d.data()) + off;
    return le ? (uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24))
              : ((uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | uint32_t(p[3]));
  }
  // Reads the ASCII value of entry at `e` (12-byte IFD entry).
  std::string Ascii(size_t e) const {
    uint16_t type = U16(e + 2);
    uint32_t count = U32(e + 4);
    if (type != 2 || count == 0 || count > 4096) return {};
    size_t off = count <= 4 ? e + 8 : U32(e + 8);
    if (!ok(off, count)) return {};
    std::string s(d.substr(off, count));
    while (!s.empty() && s.back() == '\0') s.pop_back();
    return s;
  }
};

void ParseIfd(const TiffReader& t, size_t ifd, ExifInfo* out, int depth) {
  if (depth > 2 || !t.ok(ifd, 2)) return;
  uint16_t n = t.U16(ifd);
  for (uint16_t i = 0; i < n; ++i) {
    size_t e = ifd + 2 + size_t{i} * 12;
    if (!t.ok(e, 12)) return;
    switch (t.U16(e)) {
      case 0x010F: out->make = t.Ascii(e); break;
      case 0x0110: out->model = t.Ascii(e); break;
      case 0x0132: out->datetime = t.Ascii(e); break;
      case 0xA431: out->body_serial = t.Ascii(e); break;
      case 0x9290: out->subsec = t.Ascii(e); break;
      case 0x8769: ParseIfd(t, t.U32(e + 8), out, depth + 1); break;
      default: break;
    }
  }
}

bool ParseExif(std::string_view payload, ExifInfo* out) {
  if (payload.size() < 14 || payload.substr(0, 6) != std::string_view("Exif\0\0", 6)) return false;
  TiffReader t{payload.substr(6)};
  if (t.d.substr(0, 2) == "II") t.le = true;
  else if (t.d.substr(0, 2) == "MM") t.le = false;
  else return false;
  if (t.U16(2) != 42) return false;
  ParseIfd(t, t.U32(4), out, 0);
  return true;
}

// Little-endian TIFF writer for a handful of ASCII tags.
class TiffWriter {
 public:
  struct Tag {
    uint16_t id;
    std::string value;
  };
  static std::string Build(const std::vector<Tag>& ifd0, const std::vector<Tag>& exif_ifd) {
    // Layout: header(8) | IFD0 | IFD0 data | Exif IFD | Exif data.
    std::string out = std::string("II*\0", 4);
    Put32(&out, 8);
    size_t ifd0_size = 2 + 12 * (ifd0.size() + 1) + 4;
    size_t ifd0_data = 8 + ifd0_size;
    size_t data_size = 0;
    for (const Tag& t : ifd0) data_size += t.value.size() + 1 > 4 ? t.value.size() + 1 : 0;
    size_t exif_off = ifd0_data + data_size;
    WriteIfd(&out, ifd0, ifd0_data, exif_off);
    WriteData(&out, ifd0);
    size_t exif_size = 2 + 12 * exif_ifd.size() + 4;
    WriteIfd(&out, exif_ifd, exif_off + exif_size, 0);
    WriteData(&out, exif_ifd);
    return out;
  }

 private:
  static void Put16(std::string* s, uint16_t v) {
    s->push_back(char(v & 0xFF));
    s->push_back(char(v >> 8));
  }
  static void Put32(std::string* s, uint32_t v) {
    for (int i = 0; i < 4; ++i) s->push_back(char((v >> (8 * i)) & 0xFF));
  }
  // exif_pointer != 0 adds the 0x8769 entry.
  static void WriteIfd(std::string* s, const std::vector<Tag>& tags, size_t data_off, size_t exif_pointer) {
    Put16(s, static_cast<uint16_t>(tags.size() + (exif_pointer ? 1 : 0)));
    size_t off = data_off;
    for (const Tag& t : tags) {
      uint32_t count = static_cast<uint32_t>(t.value.size() + 1);
      Put16(s, t.id);
      Put16(s, 2);
      Put32(s, count);
      if (count <= 4) {
        std::string v = t.value;
        v.resize(4, '\0');
        s->append(v);
      } else {
        Put32(s, static_cast<uint32_t>(off));
        off += count;
      }
    }
    if (exif_pointer) {
      Put16(s, 0x8769);
      Put16(s, 4);
      Put32(s, 1);
      Put32(s, static_cast<uint32_t>(exif_pointer));
    }
    Put32(s, 0);  // no next IFD
  }
  static void WriteData(std::string* s, const std::vector<Tag>& tags) {
    for (const Tag& t : tags) {
      if (t.value.size() + 1 > 4) {
        s->append(t.value);
        s->push_back('\0');
      }
    }
  }
};

}  // namespace

Result<JpegInfo> CheckJpeg(std::string_view data) {
  auto u = reinterpret_cast<const unsigned char*>(data.data());
  if (data.size() < 4 || u[0] != 0xFF || u[1] != 0xD8) {
    return MakeError(ErrorCode::kCorrupt, "not a JPEG: no SOI marker");
  }
  if (u[data.size() - 2] != 0xFF || u[data.size() - 1] != 0xD9) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("truncated: no EOI marker at the end of {} bytes", data.size()));
  }
  JpegInfo info;
  size_t pos = 2;
  while (true) {
    if (pos + 4 > data.size()) return MakeError(ErrorCode::kCorrupt, "truncated inside the marker segments");
    if (u[pos] != 0xFF) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("bad marker at byte {}", pos));
    }
    unsigned char m = u[pos + 1];
    if (m == 0xFF) {  // fill byte
      ++pos;
      continue;
    }
    uint16_t len = Be16(u + pos + 2);
    if (len < 2 || pos + 2 + len > data.size()) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("segment 0x{:02X} at byte {} overruns the file", m, pos));
    }
    std::string_view payload = data.substr(pos + 4, len - 2);
    if (m == 0xE1 && !info.has_exif) info.has_exif = ParseExif(payload, &info.exif);
    if ((m >= 0xC0 && m <= 0xCF) && m != 0xC4 && m != 0xC8 && m != 0xCC && payload.size() >= 5 &&
        info.width == 0) {
      auto p = reinterpret_cast<const unsigned char*>(payload.data());
      info.height = Be16(p + 1);
      info.width = Be16(p + 3);
    }
    if (m == 0xDA) break;  // start of scan: entropy-coded data follows up to EOI
    pos += 2 + len;
  }
  if (info.width <= 0 || info.height <= 0) return MakeError(ErrorCode::kCorrupt, "no frame header (SOF)");
  return info;
}

std::string BuildExifApp1(const ExifInfo& exif) {
  std::vector<TiffWriter::Tag> ifd0 = {{0x010F, exif.make}, {0x0110, exif.model}, {0x0132, exif.datetime}};
  std::vector<TiffWriter::Tag> sub = {{0x9290, exif.subsec}, {0xA431, exif.body_serial}};
  std::string payload = std::string("Exif\0\0", 6) + TiffWriter::Build(ifd0, sub);
  std::string seg = "\xFF\xE1";
  size_t len = payload.size() + 2;
  seg.push_back(char(len >> 8));
  seg.push_back(char(len & 0xFF));
  return seg + payload;
}

std::string InsertAfterSoi(std::string_view jpeg, std::string_view segment) {
  std::string out;
  out.reserve(jpeg.size() + segment.size());
  out.append(jpeg.substr(0, 2));
  out.append(segment);
  out.append(jpeg.substr(2));
  return out;
}

std::string PaddingSegment(size_t bytes) {
  if (bytes < 4) bytes = 4;
  if (bytes > 65537) bytes = 65537;
  size_t len = bytes - 2;
  std::string seg = "\xFF\xEF";
  seg.push_back(char(len >> 8));
  seg.push_back(char(len & 0xFF));
  seg.resize(bytes, '\0');
  // A deterministic, incompressible-looking filler (never 0xFF, so no false markers inside).
  uint32_t x = 2463534242u;
  for (size_t i = 4; i < bytes; ++i) {
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    seg[i] = char(x % 255);
  }
  return seg;
}

}  // namespace facerig
