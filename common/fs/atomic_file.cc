#include "common/fs/atomic_file.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <random>
#include <utility>

namespace facerig {
namespace fs = std::filesystem;
namespace {

Error ErrnoError(int err, const std::string& what) {
  ErrorCode code = (err == ENOSPC || err == EDQUOT) ? ErrorCode::kResourceExhausted
                   : (err == EACCES || err == EPERM) ? ErrorCode::kPermissionDenied
                   : (err == ENOENT)                ? ErrorCode::kNotFound
                                                    : ErrorCode::kIo;
  return MakeError(code, fmt::format("{}: {}", what, std::strerror(err)));
}

Status FsyncDir(const fs::path& dir) {
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return ErrnoError(errno, "open folder " + dir.string());
  int rc = ::fsync(fd);
  int err = errno;
  ::close(fd);
  if (rc != 0) return ErrnoError(err, "fsync folder " + dir.string());
  return OkStatus();
}

std::string TempSuffix() {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  return fmt::format(".tmp.{}.{:016x}", ::getpid(), rng());
}

}  // namespace

Status MakeDirsDurable(const fs::path& dir) {
  if (dir.empty()) return OkStatus();
  std::error_code ec;
  if (fs::is_directory(dir, ec)) return OkStatus();
  FR_RETURN_IF_ERROR(MakeDirsDurable(dir.parent_path()));
  if (::mkdir(dir.c_str(), 0755) != 0 && errno != EEXIST) {
    return ErrnoError(errno, "create folder " + dir.string());
  }
  fs::path parent = dir.parent_path().empty() ? fs::path(".") : dir.parent_path();
  return FsyncDir(parent);
}

Status AtomicWriteFile(const fs::path& path, std::string_view data) { return AtomicWriteFileParts(path, {data}); }

Status AtomicWriteFileParts(const fs::path& path, const std::vector<std::string_view>& parts) {
  FR_ASSIGN_OR_RETURN(AtomicFileWriter w, AtomicFileWriter::Create(path));
  for (std::string_view data : parts) FR_RETURN_IF_ERROR(w.Append(data));
  return w.Commit();
}

Result<AtomicFileWriter> AtomicFileWriter::Create(const fs::path& path) {
  fs::path dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  FR_RETURN_IF_ERROR(MakeDirsDurable(dir));
  fs::path tmp = path;
  tmp += TempSuffix();
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return ErrnoError(errno, "create " + tmp.string());
  return AtomicFileWriter(path, std::move(dir), std::move(tmp), fd);
}

AtomicFileWriter::AtomicFileWriter(AtomicFileWriter&& o) noexcept
    : path_(std::move(o.path_)),
      dir_(std::move(o.dir_)),
      tmp_(std::move(o.tmp_)),
      fd_(std::exchange(o.fd_, -1)),
      bytes_(o.bytes_) {}

AtomicFileWriter& AtomicFileWriter::operator=(AtomicFileWriter&& o) noexcept {
  if (this != &o) {
    Abort();
    path_ = std::move(o.path_);
    dir_ = std::move(o.dir_);
    tmp_ = std::move(o.tmp_);
    fd_ = std::exchange(o.fd_, -1);
    bytes_ = o.bytes_;
  }
  return *this;
}

AtomicFileWriter::~AtomicFileWriter() { Abort(); }

void AtomicFileWriter::Abort() {
  if (fd_ < 0) return;
  ::close(fd_);
  ::unlink(tmp_.c_str());
  fd_ = -1;
}

Status AtomicFileWriter::Fail(int err, const std::string& what) {
  Abort();
  return ErrnoError(err, what + " " + path_.string());
}

Status AtomicFileWriter::Append(std::string_view data) {
  if (fd_ < 0) return MakeError(ErrorCode::kFailedPrecondition, "write to a closed file " + path_.string());
  const uint64_t start = bytes_;
  size_t off = 0;
  while (off < data.size()) {
    ssize_t n = ::write(fd_, data.data() + off, data.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      return Fail(errno, "write");
    }
    off += static_cast<size_t>(n);
  }
  bytes_ += data.size();
  // Start this piece's write-back now; errors surface in Commit()'s fsync.
  if (!data.empty()) {
    (void)::sync_file_range(fd_, static_cast<off_t>(start), static_cast<off_t>(data.size()), SYNC_FILE_RANGE_WRITE);
  }
  return OkStatus();
}

Status AtomicFileWriter::Commit() {
  if (fd_ < 0) return MakeError(ErrorCode::kFailedPrecondition, "commit of a closed file " + path_.string());
  if (::fsync(fd_) != 0) return Fail(errno, "fsync");
  const int fd = std::exchange(fd_, -1);
  if (::close(fd) != 0) {
    int err = errno;
    ::unlink(tmp_.c_str());
    return ErrnoError(err, "close " + path_.string());
  }
  if (::rename(tmp_.c_str(), path_.c_str()) != 0) {
    int err = errno;
    ::unlink(tmp_.c_str());
    return ErrnoError(err, "rename into " + path_.string());
  }
  return FsyncDir(dir_);
}

namespace {
// Opens `path` for reading and gives its size (fstat).
Result<std::pair<int, uint64_t>> OpenForRead(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return MakeError(ErrorCode::kNotFound, "no such file: " + path.string());
    return ErrnoError(errno, "cannot read " + path.string());
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return ErrnoError(err, "stat " + path.string());
  }
  return std::pair<int, uint64_t>(fd, static_cast<uint64_t>(st.st_size));
}

// Reads up to `n` bytes at the file's position (fewer only at its end); -1 with errno on failure.
ssize_t ReadFull(int fd, char* buf, size_t n) {
  size_t got = 0;
  while (got < n) {
    const ssize_t r = ::read(fd, buf + got, n - got);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) return -1;
    if (r == 0) break;
    got += static_cast<size_t>(r);
  }
  return static_cast<ssize_t>(got);
}
}  // namespace

Result<std::string> ReadFile(const fs::path& path) {
  FR_ASSIGN_OR_RETURN(auto opened, OpenForRead(path));
  const auto [fd, size] = opened;
  std::string out(size, '\0');
  ssize_t r = ReadFull(fd, out.data(), out.size());
  if (r >= 0 && static_cast<size_t>(r) < size) out.resize(static_cast<size_t>(r));  // it shrank since fstat
  if (r >= 0 && static_cast<size_t>(r) == size) {  // it may have grown since fstat: read to its end
    char more[65536];
    while (true) {
      const ssize_t m = ReadFull(fd, more, sizeof more);
      if (m < 0) r = -1;
      if (m <= 0) break;
      out.append(more, static_cast<size_t>(m));
    }
  }
  const int err = errno;
  ::close(fd);
  if (r < 0) return ErrnoError(err, "read failed: " + path.string());
  return out;
}

Result<bool> FileEquals(const fs::path& path, std::string_view bytes) {
  FR_ASSIGN_OR_RETURN(auto opened, OpenForRead(path));
  const auto [fd, size] = opened;
  if (size != bytes.size()) {
    ::close(fd);
    return false;
  }
  constexpr size_t kPiece = 1 << 20;
  std::string buf(kPiece, '\0');
  size_t at = 0;
  bool same = true;
  while (same) {
    const ssize_t r = ReadFull(fd, buf.data(), kPiece);
    if (r < 0) {
      const int err = errno;
      ::close(fd);
      return ErrnoError(err, "read failed: " + path.string());
    }
    if (r == 0) break;
    const size_t n = static_cast<size_t>(r);
    same = at + n <= bytes.size() && std::memcmp(buf.data(), bytes.data() + at, n) == 0;
    at += n;
  }
  ::close(fd);
  return same && at == bytes.size();
}

Result<uint64_t> FreeBytes(const fs::path& path) {
  struct statvfs st{};
  fs::path probe = path;
  std::error_code ec;
  while (!probe.empty() && !fs::exists(probe, ec)) probe = probe.parent_path();
  if (probe.empty()) probe = ".";
  if (::statvfs(probe.c_str(), &st) != 0) return ErrnoError(errno, "statvfs " + probe.string());
  return static_cast<uint64_t>(st.f_bavail) * st.f_frsize;
}

}  // namespace facerig
