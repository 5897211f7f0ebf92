// The simulated rig's physics: 68 bodies with shutter lag, jitter and sleep, cards as folders, USB buses
// with shared bandwidth, X-sync feedback, and injectable faults. rigd's `sim` camera, trigger, feedback
// and stage backends are thin adapters over one SimWorld, so the daemon runs unchanged against it.
//
// Timing model, per release pulse at CLOCK_MONOTONIC instant r (ns) for body i in drive mode m_i:
//   open_i = r + lag_i + e,  lag_i = lag(model_i, m_i) + offset_i (+ sleep_extra if asleep),
//   offset_i ~ U(-unit_lag_spread, +unit_lag_spread) seeded per body, e ~ N(0, jitter(model_i, m_i)^2)
//   per shot, lag and jitter from shutter_timing.h (published measurements). The shutter stays open
//   for the body's "shutterspeed" setting T_i: [open_i, open_i + T_i].
// Drive mode from the body's settings: "viewfinder" = "1" is live view, else "mirrorlockup" = "1" is
// mirror lock-up (a release press first raises the mirror without exposing; the next press exposes).
// The X-sync feedback edge is emitted at open_i; the file lands on the card write_ms after the shutter
// closes and the body reports FILE_ADDED. A body is asleep when focus has not been held for sleep_after_s.
// Strobe: a pulse on the strobe line at s lights the rig for flash_duration_ms. A frame whose open
// shutter holds the whole flash is exposed by it (its image shows the subject at s); once the rig has
// fired a strobe within a second of a frame, a frame that missed the flash gets ambient_light of a
// normal exposure (it comes out dark).
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <queue>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "common/base/result.h"
#include "common/base/time.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/rig/image_source.h"
#include "hw_sim/rig/sim_options.h"

namespace facerig::sim {

struct ExposureEvent {
  int camera = 0;
  MonoNs time_ns = 0;  // exposure instant, CLOCK_MONOTONIC
};

struct CardFile {
  std::string folder;  // "/DCIM/100CANON"
  std::string name;    // "IMG_0042.JPG"
  uint64_t bytes = 0;
};

struct BodyStatus {
  std::string serial;  // what the body reports (differs under wrong_serial)
  std::string model;
  double battery_percent = 0;
  double card_free_mb = 0;
  double card_capacity_mb = 0;
  std::map<std::string, std::string> settings;  // iso, shutterspeed, aperture, whitebalance, imageformat
};

class SimWorld {
 public:
  // Cards live under `state_dir / options.card_dir`. Starts the event thread.
  SimWorld(const RigSpec& rig, const SimOptions& options, const std::filesystem::path& state_dir,
           std::unique_ptr<ImageSource> images);
  ~SimWorld();
  SimWorld(const SimWorld&) = delete;
  SimWorld& operator=(const SimWorld&) = delete;

  const RigSpec& rig() const { return rig_; }
  const SimOptions& options() const { return options_; }
  int num_cameras() const { return static_cast<int>(rig_.cameras.size()); }

  // ---- Stage: what the subject does -----------------------------------------------------------------
  void SetScene(const Scene& scene);

  // ---- GPIO side (called at the instant the line changes) -----------------------------------------
  void SetFocus(int camera, bool held, MonoNs now);
  void Release(int camera, MonoNs now);
  // The strobe line's pulse (the rig's flash); called at the instant the line changes, lock-free.
  void Strobe(MonoNs now);
  // Waits for the next X-sync edge until `deadline`; false on timeout.
  bool WaitExposure(ExposureEvent* event, MonoNs deadline);

  // ---- USB side (what libgphoto2 would do). Disconnected bodies fail kUnavailable, hung ones time out.
  Result<BodyStatus> GetStatus(int camera);
  Status SetSetting(int camera, const std::string& key, const std::string& value);
  // The USB remote-release path (gp_camera_trigger_capture): exposes after the lag, like Release().
  Status TriggerCapture(int camera);
  Result<std::vector<CardFile>> ListFiles(int camera);
  // The next FILE_ADDED event until `deadline`; nullopt on timeout.
  Result<std::optional<CardFile>> WaitFileAdded(int camera, MonoNs deadline);
  // Reads a file over the body's bus (bandwidth shared with the other bodies of that bus).
  Result<std::string> ReadFile(int camera, const CardFile& file);
  // The same, handing each piece to `sink` as its bus time ends (the order a body sends them in); an
  // error from `sink` ends the transfer with that error.
  Status ReadFileTo(int camera, const CardFile& file, const std::function<Status(std::string_view)>& sink);
  Status DeleteFile(int camera, const CardFile& file);
  // ---- The host's USB recovery (what libusb_reset_device and a hub port power cycle do) ----------------
  // A reset clears a hang whose cure is kReset; fails kUnavailable when no device is on the port.
  Status UsbReset(int camera);
  // Power off and on: clears hangs cured by a reset or a power cycle; the body re-enumerates (it is
  // awake again only once focus is held).
  Status UsbPowerCycle(int camera);
  int64_t UsbResets(int camera) const;        // how many of each the host did (tests)
  int64_t UsbPowerCycles(int camera) const;

  // ---- Faults ----------------------------------------------------------------------------------------
  Status Inject(const Fault& fault);
  void ClearFaults();
  std::vector<Fault> ActiveFaults() const;
  bool HostDiskFull() const;

  // ---- Ground truth for tests -----------------------------------------------------------------------
  double TrueLagMs(int camera) const;     // awake lag without jitter, in the body's drive mode
  double TrueJitterMs(int camera) const;  // its per-shot spread (sd)
  DriveMode TrueDriveMode(int camera) const;
  // What one bus carried since the last ResetBusActivity(): the time its transfers held it (ns), the
  // first transfer's start and the last one's end (download benchmarks: where the wall time goes).
  struct BusActivity {
    MonoNs busy_ns = 0;
    MonoNs first_start = 0;
    MonoNs last_end = 0;
    uint64_t bytes = 0;
  };
  BusActivity BusActivityOf(int bus) const;
  void ResetBusActivity();
  std::filesystem::path CardPath(int camera) const;
  // Beside the card (not on it): one line per photo the sim put on the card, "<X-sync edge, CLOCK_MONOTONIC
  // ns> <file name>", appended once the file is there. For tests: the bodies live in rigd's process and
  // die with it, so a photo not yet written at a kill never existed.
  std::filesystem::path WrittenLogPath(int camera) const;
  int64_t ExposuresEmitted() const;

 private:
  struct Body;
  struct Bus {
    MonoNs next_free = 0;
    BusActivity activity;
  };
  struct Timed {
    MonoNs t;
    int kind;  // 0 exposure, 1 file write
    int camera;
    Shot shot;
    MonoNs open_ns = 0;  // file write: the shutter's open interval
    MonoNs close_ns = 0;
    bool operator>(const Timed& o) const { return t > o.t; }
  };

  Body& body(int camera) { return *bodies_.at(camera); }
  int Resolve(const std::string& serial_or_position) const;
  // Fails like a disconnected or hung body would; call without mu_ held.
  Status UsbGate(int camera);
  static constexpr int kStrobeLine = -1;  // ring entry of the strobe line
  // Hands a line edge to the event thread, lock-free (the fire thread calls it).
  void PushRing(int camera, MonoNs now);
  void ExposeLocked(int camera, MonoNs release_ns);
  // The light a frame open over [open, close) received: sets shot.exposure_ns and shot.light. mu_ held.
  void LightLocked(Timed& ev);
  DriveMode ModeLocked(const Body& b) const;
  ShutterTiming TimingLocked(const Body& b) const;
  void DrainReleasesLocked();
  bool ReleasesPending() const;
  // The active fault of `kind` on `camera`, or nullptr. mu_ held.
  Fault* FindFault(FaultKind kind, int camera);
  void EventLoop();
  void WriterLoop();
  void WriteFileNow(Timed ev);
  double BusBandwidthBytesPerNs(int bus);

  RigSpec rig_;
  SimOptions options_;
  std::filesystem::path card_root_;
  std::unique_ptr<ImageSource> images_;

  mutable std::mutex mu_;
  std::condition_variable cv_;        // event thread
  std::condition_variable fb_cv_;     // feedback waiters
  std::condition_variable file_cv_;   // FILE_ADDED waiters
  std::vector<std::unique_ptr<Body>> bodies_;
  std::map<int, Bus> buses_;
  std::vector<Fault> faults_;
  std::priority_queue<Timed, std::vector<Timed>, std::greater<>> events_;
  std::deque<ExposureEvent> feedback_;
  std::deque<MonoNs> strobes_;  // strobe pulses of the last seconds
  Scene scene_;
  std::mt19937_64 rng_;
  int64_t exposures_ = 0;
  bool stop_ = false;
  // Release pulses from the fire thread (single producer) to the event thread (single consumer).
  static constexpr size_t kRingSize = 4096;
  std::array<std::pair<int, MonoNs>, kRingSize> ring_{};
  std::atomic<size_t> ring_head_{0}, ring_tail_{0};
  std::atomic<int64_t> ring_overflow_{0};
  std::thread thread_;
  std::mutex write_mu_;  // card writes (image generation) run on their own thread
  std::condition_variable write_cv_;
  std::deque<Timed> writes_;
  bool writer_stop_ = false;
  std::thread writer_;
};

}  // namespace facerig::sim
