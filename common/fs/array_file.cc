#include "common/fs/array_file.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cstring>

#include "common/fs/atomic_file.h"
#include "common/fs/checksum.h"

namespace facerig {

namespace {
constexpr char kMagic[] = "FRARRAY1\n";
constexpr size_t kMagicLen = sizeof(kMagic) - 1;

Result<DType> ParseDType(const std::string& s) {
  if (s == "f4") return DType::kF32;
  if (s == "f8") return DType::kF64;
  if (s == "i4") return DType::kI32;
  return MakeError(ErrorCode::kCorrupt, fmt::format("unknown dtype '{}'", s));
}

int64_t Product(const std::vector<int64_t>& s) {
  int64_t n = 1;
  for (int64_t d : s) n *= d;
  return n;
}

template <typename T>
void Append(std::string* out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));  // little-endian hosts only (x86-64, aarch64)
  out->append(b, sizeof(T));
}

template <typename T>
T Load(const char* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

double ElementAsDouble(DType d, const char* p) {
  switch (d) {
    case DType::kF32:
      return Load<float>(p);
    case DType::kF64:
      return Load<double>(p);
    case DType::kI32:
      return Load<int32_t>(p);
  }
  return 0;
}

Result<std::pair<nlohmann::json, size_t>> ParseHeader(const std::string& head, const std::filesystem::path& path) {
  if (head.size() < kMagicLen + 8 || head.compare(0, kMagicLen, kMagic) != 0) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not an array file (bad magic)", path.string()));
  }
  const uint64_t hl = Load<uint64_t>(head.data() + kMagicLen);
  if (hl > (1u << 30) || head.size() < kMagicLen + 8 + hl) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: truncated header", path.string()));
  }
  nlohmann::json h = nlohmann::json::parse(head.substr(kMagicLen + 8, hl), nullptr, false);
  if (h.is_discarded() || !h.is_object() || !h.contains("arrays") || !h["arrays"].is_array()) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: unreadable header", path.string()));
  }
  return std::make_pair(std::move(h), static_cast<size_t>(kMagicLen + 8 + hl));
}
}  // namespace

const char* DTypeName(DType d) {
  switch (d) {
    case DType::kF32:
      return "f4";
    case DType::kF64:
      return "f8";
    case DType::kI32:
      return "i4";
  }
  return "?";
}
size_t DTypeSize(DType d) { return d == DType::kF64 ? 8 : 4; }
int64_t NdArray::size() const { return Product(shape); }

NdArray ToArray(const Eigen::MatrixXd& M, DType dtype) {
  NdArray a;
  a.dtype = dtype;
  a.shape = {M.rows(), M.cols()};
  a.bytes.reserve(static_cast<size_t>(M.size()) * DTypeSize(dtype));
  for (Eigen::Index r = 0; r < M.rows(); ++r) {
    for (Eigen::Index c = 0; c < M.cols(); ++c) {
      if (dtype == DType::kF32)
        Append(&a.bytes, static_cast<float>(M(r, c)));
      else if (dtype == DType::kF64)
        Append(&a.bytes, M(r, c));
      else
        Append(&a.bytes, static_cast<int32_t>(M(r, c)));
    }
  }
  return a;
}

NdArray ToArrayF(const Eigen::MatrixXf& M) {
  NdArray a;
  a.dtype = DType::kF32;
  a.shape = {M.rows(), M.cols()};
  const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> R = M;
  a.bytes.assign(reinterpret_cast<const char*>(R.data()), static_cast<size_t>(R.size()) * sizeof(float));
  return a;
}

NdArray ToArrayI(const Eigen::MatrixXi& M) {
  NdArray a;
  a.dtype = DType::kI32;
  a.shape = {M.rows(), M.cols()};
  for (Eigen::Index r = 0; r < M.rows(); ++r) {
    for (Eigen::Index c = 0; c < M.cols(); ++c) Append(&a.bytes, static_cast<int32_t>(M(r, c)));
  }
  return a;
}

Result<Eigen::MatrixXd> ToMatrixD(const NdArray& a) {
  if (a.shape.empty()) return MakeError(ErrorCode::kCorrupt, "array without a shape");
  const int64_t rows = a.shape[0], cols = rows > 0 ? a.size() / rows : 0;
  if (static_cast<int64_t>(a.bytes.size()) != a.size() * static_cast<int64_t>(DTypeSize(a.dtype))) {
    return MakeError(ErrorCode::kCorrupt, "array size does not match its shape");
  }
  Eigen::MatrixXd M(rows, cols);
  const size_t es = DTypeSize(a.dtype);
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t c = 0; c < cols; ++c) M(r, c) = ElementAsDouble(a.dtype, a.bytes.data() + (r * cols + c) * es);
  }
  return M;
}

Result<Eigen::MatrixXi> ToMatrixI(const NdArray& a) {
  auto d = ToMatrixD(a);
  if (!d.ok()) return d.error();
  return Eigen::MatrixXi(d->cast<int>());
}

Result<const NdArray*> ArrayFileContents::Get(const std::string& name) const {
  auto it = arrays.find(name);
  if (it == arrays.end()) return MakeError(ErrorCode::kCorrupt, fmt::format("no array '{}'", name));
  return &it->second;
}

Status WriteArrayFile(const std::filesystem::path& path, const ArrayFileContents& c) {
  std::string payload;
  nlohmann::json arrays = nlohmann::json::array();
  for (const auto& [name, a] : c.arrays) {
    if (static_cast<int64_t>(a.bytes.size()) != a.size() * static_cast<int64_t>(DTypeSize(a.dtype))) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("{}: array '{}' size does not match its shape", path.string(), name));
    }
    while (payload.size() % 8) payload.push_back('\0');
    arrays.push_back({{"name", name},
                      {"dtype", DTypeName(a.dtype)},
                      {"shape", a.shape},
                      {"offset", payload.size()},
                      {"bytes", a.bytes.size()}});
    payload += a.bytes;
  }
  nlohmann::json h{
      {"meta", c.meta}, {"arrays", arrays}, {"payload_sha256", Sha256Hex(payload)}, {"payload_bytes", payload.size()}};
  std::string head = h.dump();
  while ((kMagicLen + 8 + head.size()) % 8) head.push_back(' ');
  std::string out(kMagic, kMagicLen);
  Append(&out, static_cast<uint64_t>(head.size()));
  out += head;
  out += payload;
  return AtomicWriteFile(path, out);
}

Result<ArrayFileContents> ReadArrayFile(const std::filesystem::path& path) {
  auto data = ReadFile(path);
  if (!data.ok()) return data.error();
  auto h = ParseHeader(*data, path);
  if (!h.ok()) return h.error();
  const auto& [head, start] = *h;
  std::string_view payload(data->data() + start, data->size() - start);
  if (!head.contains("payload_sha256") || Sha256Hex(payload) != head["payload_sha256"].get<std::string>()) {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("{}: checksum mismatch (damaged or truncated file)", path.string()));
  }
  ArrayFileContents c;
  c.meta = head.value("meta", nlohmann::json::object());
  try {
    for (const auto& e : head["arrays"]) {
      auto dt = ParseDType(e.at("dtype").get<std::string>());
      if (!dt.ok()) return dt.error().WithContext(path.string());
      NdArray a;
      a.dtype = *dt;
      a.shape = e.at("shape").get<std::vector<int64_t>>();
      const size_t off = e.at("offset").get<size_t>(), n = e.at("bytes").get<size_t>();
      if (off + n > payload.size() || static_cast<int64_t>(n) != a.size() * static_cast<int64_t>(DTypeSize(a.dtype))) {
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}: array outside the payload", path.string()));
      }
      a.bytes.assign(payload.substr(off, n));
      c.arrays[e.at("name").get<std::string>()] = std::move(a);
    }
  } catch (const nlohmann::json::exception& ex) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: bad header: {}", path.string(), ex.what()));
  }
  return c;
}

ArrayFileReader::ArrayFileReader(ArrayFileReader&& o) noexcept
    : path_(std::move(o.path_)),
      fd_(o.fd_),
      payload_(o.payload_),
      meta_(std::move(o.meta_)),
      payload_sha256_(std::move(o.payload_sha256_)),
      entries_(std::move(o.entries_)) {
  o.fd_ = -1;
}
ArrayFileReader& ArrayFileReader::operator=(ArrayFileReader&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    path_ = std::move(o.path_);
    fd_ = o.fd_;
    payload_ = o.payload_;
    meta_ = std::move(o.meta_);
    payload_sha256_ = std::move(o.payload_sha256_);
    entries_ = std::move(o.entries_);
    o.fd_ = -1;
  }
  return *this;
}
ArrayFileReader::~ArrayFileReader() {
  if (fd_ >= 0) ::close(fd_);
}

Result<ArrayFileReader> ArrayFileReader::Open(const std::filesystem::path& path) {
  ArrayFileReader r;
  r.path_ = path;
  r.fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (r.fd_ < 0) {
    return MakeError(errno == ENOENT ? ErrorCode::kNotFound : ErrorCode::kIo,
                     fmt::format("{}: {}", path.string(), std::strerror(errno)));
  }
  std::string head(kMagicLen + 8, '\0');
  if (::pread(r.fd_, head.data(), head.size(), 0) != static_cast<ssize_t>(head.size())) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: truncated", path.string()));
  }
  if (head.compare(0, kMagicLen, kMagic) != 0) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not an array file (bad magic)", path.string()));
  }
  const uint64_t hl = Load<uint64_t>(head.data() + kMagicLen);
  if (hl > (1u << 30)) return MakeError(ErrorCode::kCorrupt, fmt::format("{}: bad header length", path.string()));
  head.resize(kMagicLen + 8 + hl);
  if (::pread(r.fd_, head.data() + kMagicLen + 8, hl, static_cast<off_t>(kMagicLen + 8)) != static_cast<ssize_t>(hl)) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: truncated header", path.string()));
  }
  auto h = ParseHeader(head, path);
  if (!h.ok()) return h.error();
  r.payload_ = static_cast<int64_t>(h->second);
  const off_t file_size = ::lseek(r.fd_, 0, SEEK_END);
  try {
    r.meta_ = h->first.value("meta", nlohmann::json::object());
    r.payload_sha256_ = h->first.value("payload_sha256", "");
    for (const auto& e : h->first["arrays"]) {
      auto dt = ParseDType(e.at("dtype").get<std::string>());
      if (!dt.ok()) return dt.error().WithContext(path.string());
      Entry en{*dt, e.at("shape").get<std::vector<int64_t>>(), e.at("offset").get<int64_t>(),
               e.at("bytes").get<int64_t>()};
      if (r.payload_ + en.offset + en.bytes > file_size ||
          en.bytes != Product(en.shape) * static_cast<int64_t>(DTypeSize(*dt))) {
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}: array outside the file (truncated?)", path.string()));
      }
      r.entries_[e.at("name").get<std::string>()] = std::move(en);
    }
  } catch (const nlohmann::json::exception& ex) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: bad header: {}", path.string(), ex.what()));
  }
  return r;
}

Result<std::vector<int64_t>> ArrayFileReader::Shape(const std::string& name) const {
  auto it = entries_.find(name);
  if (it == entries_.end())
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: no array '{}'", path_.string(), name));
  return it->second.shape;
}

Status ArrayFileReader::Read(const std::string& name, int64_t first, int64_t count, double* out) const {
  auto it = entries_.find(name);
  if (it == entries_.end())
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: no array '{}'", path_.string(), name));
  const Entry& e = it->second;
  const int64_t es = static_cast<int64_t>(DTypeSize(e.dtype));
  if (first < 0 || count < 0 || (first + count) * es > e.bytes) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: read past the end of '{}'", path_.string(), name));
  }
  std::string buf(static_cast<size_t>(count * es), '\0');
  size_t done = 0;
  while (done < buf.size()) {
    ssize_t n = ::pread(fd_, buf.data() + done, buf.size() - done,
                        static_cast<off_t>(payload_ + e.offset + first * es + static_cast<int64_t>(done)));
    if (n <= 0) return MakeError(ErrorCode::kIo, fmt::format("{}: read failed", path_.string()));
    done += static_cast<size_t>(n);
  }
  if (e.dtype == DType::kF32) {
    const float* f = reinterpret_cast<const float*>(buf.data());  // buf is suitably aligned (std::string)
    for (int64_t k = 0; k < count; ++k) out[k] = f[k];
  } else {
    for (int64_t k = 0; k < count; ++k) out[k] = ElementAsDouble(e.dtype, buf.data() + k * es);
  }
  return OkStatus();
}

}  // namespace facerig
