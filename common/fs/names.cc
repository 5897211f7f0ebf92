#include "common/fs/names.h"

#include <fmt/format.h>

namespace facerig {

Status CheckSafeName(std::string_view name, std::string_view what) {
  if (name.empty() || name.size() > 64) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{} must be 1 to 64 characters", what));
  }
  if (name.front() == '-') {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{} must not start with '-'", what));
  }
  for (char c : name) {
    bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
              c == '-';
    if (!ok) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("{} may only hold letters, digits, '_' and '-'", what));
    }
  }
  return OkStatus();
}

}  // namespace facerig
