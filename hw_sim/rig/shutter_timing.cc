#include "hw_sim/rig/shutter_timing.h"

namespace facerig::sim {
namespace {
// [D]: mirror lock-up takes the 400D from ~115 ms to ~66 ms.
constexpr double kLockupRatio = 66.0 / 115.0;
// [IRR]: an electronic-first-curtain release with the mirror up, against the mechanical one.
constexpr double kLiveViewRatio = 52.0 / 123.0;

ShutterTimingTable FromViewfinder(double lag_ms, double jitter_ms) {
  // The spread scales with the lag (assumption stated in the header).
  return {{DriveMode::kViewfinder, {lag_ms, jitter_ms}},
          {DriveMode::kMirrorLockup, {lag_ms * kLockupRatio, jitter_ms * kLockupRatio}},
          {DriveMode::kLiveView, {lag_ms * kLiveViewRatio, jitter_ms * kLiveViewRatio}}};
}
}  // namespace

ShutterTimingTable DefaultShutterTiming(const std::string& model, double fallback_lag_ms) {
  if (model == "Canon EOS 5DS R" || model == "Canon EOS 5DS") return FromViewfinder(55, 3);  // [IR1], [B14] 400D
  if (model == "Canon EOS 1300D") return FromViewfinder(97, 7);                              // [B14] 700D
  if (model == "Canon EOS 700D") return FromViewfinder(97, 7);                               // [B14]
  if (model == "Canon EOS 400D") return FromViewfinder(117, 3);                              // [B14], [D]
  return FromViewfinder(fallback_lag_ms, 7);
}

}  // namespace facerig::sim
