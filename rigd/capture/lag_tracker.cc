#include "rigd/capture/lag_tracker.h"

#include <algorithm>
#include <cmath>

namespace facerig::rigd {
namespace {
constexpr double kClipSd = 4;     // residuals beyond this many sd are clipped
constexpr double kMinSdMs = 0.1;  // floor of the clip scale (a body whose jitter was measured as 0)
}  // namespace

void LagTracker::Seed(int64_t calibration_id, const std::string& serial, double lag_ms, double stddev_ms, int samples) {
  auto it = bodies_.find(serial);
  if (it != bodies_.end() && it->second.calibration_id == calibration_id) return;
  Body b;
  b.calibration_id = calibration_id;
  b.mean = lag_ms;
  b.var = stddev_ms * stddev_ms;
  b.samples = std::max(samples, 1);
  bodies_[serial] = b;
}

void LagTracker::Observe(const std::string& serial, double x) {
  auto it = bodies_.find(serial);
  if (it == bodies_.end() || alpha_ <= 0 || !std::isfinite(x)) return;
  Body& b = it->second;
  const double w = std::max(alpha_, 1.0 / (b.samples + 1));
  const double s = std::max(std::sqrt(b.var), kMinSdMs);
  const double r = x - b.mean;
  ++b.samples;
  ++b.tracked;
  if (std::abs(r) > kClipSd * s) {
    if (b.pending && (b.pending_x - b.mean > 0) == (r > 0)) {
      b.mean = 0.5 * (b.pending_x + x);  // the lag moved: follow it now
      b.pending = false;
      ++b.jumps;
      return;
    }
    b.pending = true;
    b.pending_x = x;
    b.mean += w * std::clamp(r, -kClipSd * s, kClipSd * s);
    return;
  }
  b.pending = false;
  b.mean += w * r;
  b.var = (1 - w) * (b.var + w * r * r);
}

std::optional<LagEstimate> LagTracker::Get(const std::string& serial) const {
  auto it = bodies_.find(serial);
  if (it == bodies_.end()) return std::nullopt;
  const Body& b = it->second;
  return LagEstimate{b.mean, std::sqrt(b.var), b.samples, b.tracked, b.jumps, b.calibration_id};
}

}  // namespace facerig::rigd
