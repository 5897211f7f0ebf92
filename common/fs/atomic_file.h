// Crash-safe file writes: data goes to a temporary file in the target's folder, is fsync'ed, renamed
// over the target and the folder is fsync'ed, so a reader (or a restart after SIGKILL or power loss)
// sees either the old file or the complete new one, never a torn one.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "common/base/result.h"

namespace facerig {

// Writes `data` to `path` atomically. Creates missing parent folders (and fsyncs them).
// ENOSPC/EDQUOT come back as kResourceExhausted; the temporary file is removed on any failure.
Status AtomicWriteFile(const std::filesystem::path& path, std::string_view data);
// The same for a file made of `parts` written one after another (large files assembled without a copy).
Status AtomicWriteFileParts(const std::filesystem::path& path, const std::vector<std::string_view>& parts);

// The same written piece by piece as the bytes arrive (a file streamed off a camera): Append() writes
// each piece to the temporary file and starts its write-back to the disk at once (sync_file_range
// SYNC_FILE_RANGE_WRITE, which does not wait), so that Commit()'s fsync finds little left to write.
// Commit() fsyncs, renames over `path` and fsyncs the folder; until then `path` is untouched. Without a
// Commit() (an error, a failed check of the bytes, destruction) the temporary file is removed.
class AtomicFileWriter {
 public:
  // Creates missing parent folders (and fsyncs them) and the temporary file.
  static Result<AtomicFileWriter> Create(const std::filesystem::path& path);
  AtomicFileWriter(AtomicFileWriter&& o) noexcept;
  AtomicFileWriter& operator=(AtomicFileWriter&& o) noexcept;
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;
  ~AtomicFileWriter();

  // ENOSPC/EDQUOT come back as kResourceExhausted (the temporary file is then removed).
  Status Append(std::string_view data);
  Status Commit();
  // Removes the temporary file; `path` is untouched. Also what the destructor does without a Commit().
  void Abort();
  uint64_t bytes() const { return bytes_; }

 private:
  AtomicFileWriter(std::filesystem::path path, std::filesystem::path dir, std::filesystem::path tmp, int fd)
      : path_(std::move(path)), dir_(std::move(dir)), tmp_(std::move(tmp)), fd_(fd) {}
  Status Fail(int err, const std::string& what);
  std::filesystem::path path_, dir_, tmp_;  // the target, its folder, the temporary file
  int fd_ = -1;
  uint64_t bytes_ = 0;
};

// Reads a whole file. kNotFound if it does not exist.
Result<std::string> ReadFile(const std::filesystem::path& path);
// Whether the file holds exactly `bytes`: read back in 1 MiB pieces and compared as they come (no copy of
// the whole file). kNotFound if it does not exist.
Result<bool> FileEquals(const std::filesystem::path& path, std::string_view bytes);

// Creates `dir` and its parents, fsyncing each created folder's parent.
Status MakeDirsDurable(const std::filesystem::path& dir);

// Bytes available to an unprivileged writer on the file system holding `path` (statvfs f_bavail).
Result<uint64_t> FreeBytes(const std::filesystem::path& path);

}  // namespace facerig
