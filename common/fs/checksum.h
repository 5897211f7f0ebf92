// SHA-256 checksums (lower-case hex) of byte strings and files, as stored in the image table.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "common/base/result.h"

namespace facerig {

std::string Sha256Hex(std::string_view data);
Result<std::string> Sha256File(const std::filesystem::path& path);

}  // namespace facerig
