// Groups GPIO lines into libgpiod 1.6 bulk requests. A gpiod_line_bulk holds at most
// GPIOD_LINE_BULK_MAX_LINES (64) lines, all of one chip, so 68 release lines need two or more requests.
#pragma once

#include <string>
#include <vector>

#include "common/rig/rig_spec.h"

namespace facerig {

constexpr int kGpiodBulkMaxLines = 64;  // GPIOD_LINE_BULK_MAX_LINES in libgpiod 1.6

struct LineRequestPlan {
  std::string chip;
  std::vector<int> offsets;   // at most kGpiodBulkMaxLines, ascending
  std::vector<int> cameras;   // camera index of each offset, same order
};

// One plan entry per (chip, chunk of <= 64 lines). `lines[i]` is camera i's line (absent = skipped).
std::vector<LineRequestPlan> PlanLineRequests(const std::vector<std::optional<GpioLine>>& lines);

}  // namespace facerig
