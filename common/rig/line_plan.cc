#include "common/rig/line_plan.h"

#include <algorithm>
#include <map>

namespace facerig {

std::vector<LineRequestPlan> PlanLineRequests(const std::vector<std::optional<GpioLine>>& lines) {
  std::map<std::string, std::vector<std::pair<int, int>>> by_chip;  // chip -> (offset, camera)
  for (size_t i = 0; i < lines.size(); ++i) {
    if (lines[i]) by_chip[lines[i]->chip].emplace_back(lines[i]->offset, static_cast<int>(i));
  }
  std::vector<LineRequestPlan> plans;
  for (auto& [chip, entries] : by_chip) {
    std::sort(entries.begin(), entries.end());
    for (size_t start = 0; start < entries.size(); start += kGpiodBulkMaxLines) {
      LineRequestPlan p;
      p.chip = chip;
      size_t end = std::min(entries.size(), start + kGpiodBulkMaxLines);
      for (size_t k = start; k < end; ++k) {
        p.offsets.push_back(entries[k].first);
        p.cameras.push_back(entries[k].second);
      }
      plans.push_back(std::move(p));
    }
  }
  return plans;
}

}  // namespace facerig
