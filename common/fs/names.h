// Validation of names that become path components (subject ids, expressions, positions): operator and
// network input never reaches the file system unchecked.
#pragma once

#include <string_view>

#include "common/base/result.h"

namespace facerig {

// A safe name: 1..64 characters of [A-Za-z0-9_-], not starting with '-'. No dots, slashes or spaces,
// so "..", "a/b" and absolute paths are impossible. `what` names the field in the error.
Status CheckSafeName(std::string_view name, std::string_view what);

}  // namespace facerig
