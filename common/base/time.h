// Monotonic time helpers. All device timing in facerig is CLOCK_MONOTONIC nanoseconds (MonoNs), the
// clock that libgpiod line events and clock_nanosleep(TIMER_ABSTIME) share.
#pragma once

#include <cstdint>
#include <string>

namespace facerig {

using MonoNs = int64_t;  // nanoseconds on CLOCK_MONOTONIC

constexpr MonoNs kNsPerUs = 1'000;
constexpr MonoNs kNsPerMs = 1'000'000;
constexpr MonoNs kNsPerS = 1'000'000'000;

MonoNs NowMono();
// Sleeps until the absolute monotonic instant `t` (returns at once if it has passed).
void SleepUntilMono(MonoNs t);
// Sleeps until `t - spin_ns`, then busy-waits to `t`: sub-scheduler-tick accuracy for trigger lines.
void SleepUntilMonoSpin(MonoNs t, MonoNs spin_ns);
inline double NsToMs(MonoNs ns) { return static_cast<double>(ns) / 1e6; }
inline MonoNs MsToNs(double ms) { return static_cast<MonoNs>(ms * 1e6); }

// Seconds since construction, for stage timings in logs and reports.
struct Stopwatch {
  MonoNs t0 = NowMono();
  double s() const { return static_cast<double>(NowMono() - t0) / 1e9; }
};

// Time the calling thread has spent runnable but waiting for a CPU since it started (the kernel's
// run_delay, field 2 of /proc/thread-self/schedstat), in ns; -1 where the kernel does not report it.
MonoNs ThreadRunDelayNs();

// How long work on this thread took by itself: wall time less the time the thread waited for a CPU
// meanwhile. For work that waits on a device (a USB transfer), it is the device's time whatever the
// host's load; where run_delay is not reported it is the wall time.
struct OwnTimer {
  MonoNs wall0 = NowMono();
  MonoNs delay0 = ThreadRunDelayNs();
  MonoNs ns() const;
};

// Wall-clock time as UTC ISO 8601 with milliseconds ("2026-12-13T03:50:58.123Z").
std::string WallNowIso8601();
// Wall-clock time as a compact stamp for names ("20261213T035058").
std::string WallNowCompact();

}  // namespace facerig
