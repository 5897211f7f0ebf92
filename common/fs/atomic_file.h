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

// Reads a whole file. kNotFound if it does not exist.
Result<std::string> ReadFile(const std::filesystem::path& path);

// Creates `dir` and its parents, fsyncing each created folder's parent.
Status MakeDirsDurable(const std::filesystem::path& dir);

// Bytes available to an unprivileged writer on the file system holding `path` (statvfs f_bavail).
Result<uint64_t> FreeBytes(const std::filesystem::path& path);

}  // namespace facerig
