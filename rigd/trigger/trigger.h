// Firing the shutters. A Trigger releases each body at its own absolute CLOCK_MONOTONIC instant and
// reports when each release actually happened. Implementations, registered by name:
//   "gpio"  libgpiod 1.6 output lines (focus held to keep bodies awake, release pulses), fired from a
//           SCHED_FIFO thread with absolute clock_nanosleep deadlines and a short spin before each.
//   "usb"   gphoto2 trigger_capture on every camera worker in parallel, each at its instant; PTP adds
//           tens of ms of variable latency, so its exposure spread is large and reported as measured.
// Plug-in backends (rigd/backend/rig_backend.h) bring their own trigger, usually MakeLineTrigger over
// their own LineDriver (the sim's drives hw_sim's lines with the same scheduler as "gpio").
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/base/time.h"
#include "common/rig/rig_spec.h"

namespace facerig::rigd {
class CameraWorker;

struct Release {
  int camera = 0;    // rig index
  MonoNs at_ns = 0;  // planned release instant
};

// What one trigger does: the release of each body and, for flash-window sync, the strobe line's edge
// (after every release: the flash comes while the shutters are open).
struct FirePlan {
  FirePlan() = default;
  FirePlan(std::vector<Release> r) : releases(std::move(r)) {}  // NOLINT(google-explicit-constructor)
  std::vector<Release> releases;
  MonoNs strobe_ns = 0;  // planned strobe instant; 0 = no strobe
};

struct FireResult {
  // When the fire thread starts too late for the plan's first release (the host stalled between
  // planning and firing), the whole plan is shifted later by this much: relative timing, which is
  // what sync needs, is kept. Planned instants + shift_ns are what was aimed at.
  MonoNs shift_ns = 0;
  std::vector<MonoNs> fired_ns;  // actual release instant per entry of the plan (0 = not fired)
  std::vector<std::string> errors;  // per entry: why it did not fire ("" = fired)
  MonoNs strobe_fired_ns = 0;       // when the strobe line rose (0 = not fired / not planned)
  std::string strobe_error;         // why it did not ("" = fired or not planned)
};

class Trigger {
 public:
  virtual ~Trigger() = default;
  virtual std::string name() const = 0;
  // Half-press on every body (keeps them awake and metered), or let go.
  virtual Status SetFocus(bool held) = 0;
  // Fires the plan; returns when every release (and the strobe) is done or failed.
  virtual Result<FireResult> Fire(const FirePlan& plan) = 0;
  // Whether Fire can drive a strobe line.
  virtual bool has_strobe() const { return false; }
};

struct TriggerContext {
  const RigSpec* rig = nullptr;
  std::vector<CameraWorker*> cameras;         // "usb": one per rig index
  bool realtime = true;                       // SCHED_FIFO for the fire thread
  double pulse_ms = 40;                       // release pulse width
};

// The built-in triggers: "gpio", "usb".
Result<std::unique_ptr<Trigger>> CreateTrigger(const std::string& name, const TriggerContext& context);
std::vector<std::string> TriggerNames();

// ---- Building blocks shared by line-based triggers (exposed for tests and benchmarks) ---------------

// Sets output lines. Called only from the fire thread.
class LineDriver {
 public:
  virtual ~LineDriver() = default;
  virtual Status SetRelease(const std::vector<int>& cameras, bool active) = 0;
  virtual Status SetFocus(bool held) = 0;
  virtual Status SetStrobe(bool active) {
    (void)active;
    return MakeError(ErrorCode::kUnavailable, "this trigger has no strobe line (\"strobe\" in the rig file)");
  }
  virtual bool has_strobe() const { return false; }
};

// Runs release plans on one dedicated thread: SCHED_FIFO (priority 80) when permitted, otherwise the
// normal scheduler with a warning. Each group of releases due within 20 us of each other is set with
// one driver call at its deadline, reached by clock_nanosleep(TIMER_ABSTIME) to 50 ms before, then a spin (so the
// thread busy-waits through a whole plan: timer wake-ups on VMs can be milliseconds late).
class FireScheduler {
 public:
  explicit FireScheduler(bool realtime);
  ~FireScheduler();
  bool realtime_active() const;
  // Releases in time order, then the strobe (which must not come before the last release).
  Result<FireResult> Run(const FirePlan& plan, LineDriver& driver, MonoNs pulse_ns);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A trigger named `name` that runs plans on a FireScheduler over `driver` (gpio's, or a plug-in's).
std::unique_ptr<Trigger> MakeLineTrigger(std::string name, std::unique_ptr<LineDriver> driver,
                                         const TriggerContext& context);

// Tries mlockall(MCL_CURRENT | MCL_FUTURE); false (and a warning) when not permitted. Call it before the
// process starts its threads: it first makes kLockedThreadStackBytes the default stack of threads created
// afterwards (std::thread included), because MCL_FUTURE makes every stack resident: with glibc's 8 MB
// default, rigd's ~80 long-lived threads (68 camera workers, downloads, control workers) held over 600 MB.
// No rigd thread recurses deeply (parsing is depth-limited to kMaxJsonDepth; libjpeg and SQLite use the
// heap), and an overflow hits the guard page rather than memory.
constexpr size_t kLockedThreadStackBytes = 512 * 1024;
bool LockMemory();

}  // namespace facerig::rigd
