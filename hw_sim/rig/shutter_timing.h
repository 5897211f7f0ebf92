// Shutter timing of simulated bodies, per body model and drive mode, from published measurements.
//
// A body released over its remote socket exposes lag_ms later (X-sync edge = first curtain fully open),
// with a shot-to-shot spread jitter_ms (one standard deviation, Gaussian). Each unit also carries a fixed
// offset from its model's lag (SimOptions::unit_lag_spread_ms), which lag calibration can remove; the
// per-shot spread it cannot. The drive mode changes both:
//   viewfinder     the mirror flips up on each release (the slowest and least steady release);
//   mirror_lockup  the first release press raises the mirror, the next one exposes; the exposing press
//                  then only has the shutter and aperture to move;
//   live_view      the mirror is already up; the release runs the (electronic first curtain) shutter.
//
// Sources of the defaults (DefaultShutterTiming; every value can be replaced in the sim config):
//   [B14] W. Brandt, "An experiment to measure the shutter lag of a Canon DSLR using an Arduino
//         microcontroller", 2014: EOS 400D 117 +- 3 ms, EOS 700D 97 +- 7 ms (viewfinder, manual focus).
//   [D]   doc-diy.net, "Shutter lag measurements - Canon EOS 400D": ~115 ms without and ~66 ms with mirror
//         lock-up, i.e. lock-up takes the lag to 0.57 of the viewfinder lag.
//   [IR1] Imaging Resource, Canon EOS-1D timings: 54 ms manual focus awake, 39 ms prefocused (a pro body
//         built for a short, stable release).
//   [IRR] Imaging Resource, Canon EOS R performance: prefocused 52 ms with electronic first curtain,
//         123 ms with the mechanical shutter (the closest published Canon figure for a release with the
//         mirror out of the way).
// Assumptions, where no measurement of the exact body was found (stated, not measured):
//   - the 5DS R is timed like the pro bodies of [IR1] (55 ms, the figure Canon states for its 1D class)
//     with the steadiest spread measured on a Canon body in [B14] (3 ms);
//   - the 1300D is timed like its sibling of the same class, the 700D of [B14] (97 +- 7 ms);
//   - under mirror lock-up and live view the spread scales with the lag (same relative spread).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/rig/rig_spec.h"

namespace facerig::sim {

using facerig::DriveMode;

struct ShutterTiming {
  double lag_ms = 0;     // release-to-exposure lag of an awake, prefocused body, ms
  double jitter_ms = 0;  // shot-to-shot standard deviation of that lag, ms
};

// Per drive mode, in DriveMode order.
using ShutterTimingTable = std::map<DriveMode, ShutterTiming>;

// The published (or, where marked above, assumed) timing of `model` (libgphoto2's name); for a model not
// in the table, `fallback_lag_ms` with the entry-level spread of [B14] and the ratios of [D] / [IRR].
ShutterTimingTable DefaultShutterTiming(const std::string& model, double fallback_lag_ms);

}  // namespace facerig::sim
