// The capture sequence and everything around it: pre-flight, lag calibration, capture/retake.
//
// Sync: with lags lag_i (ms, release-to-exposure: the latest calibration's, refined by the X-sync edges
// of every shot since, LagTracker), a capture plans
//   t0 = now + lead + max_i lag_i,   release_i = t0 - lag_i,
// so every exposure lands at t0. The X-sync edges give each exposure e_i; the shutter spread is
// max_i e_i - min_i e_i over the bodies that reported. With compensate_lag off every body is released
// at t0 - max lag (all at once).
// Flash-window sync (capture.sync flash_window): each shutter is open over [o_i, o_i + T] (T =
// flash_shutter) and the strobe fires at the middle of the planned common window,
//   s = (max_i o^_i + min_i o^_i + T - d) / 2,  o^_i = release_i + lag_i,  d = flash_duration_ms,
// so the jitter may move each opening by the margin (min o^ + T - max o^ - d) / 2 either way. After the
// shot a body whose measured window [e_i, e_i + T] does not hold [s, s + d] is flagged flash_missed;
// when none is, every frame saw the same flash and the effective spread is d.
// The spread (effective) above spread_limit_ms flags the capture for a retake. The timing verdict is
// stored (Store::SetCaptureTiming) before the download starts.
#pragma once

#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/session/store.h"
#include "rigd/capture/hardware.h"
#include "rigd/capture/lag_tracker.h"
#include "rigd/config/daemon_config.h"
#include "rigd/download/downloader.h"

namespace facerig::rigd {

struct PreflightProblem {
  std::string camera;   // position ("" for the host)
  std::string problem;
  std::string fix;
};

struct PreflightReport {
  bool ok = false;
  int cameras_ready = 0;
  std::vector<PreflightProblem> problems;
  // What does not stop a session but costs it (e.g. a USB bus carrying more than its share).
  std::vector<std::string> advice;
  nlohmann::json ToJson() const;
};

struct CaptureReport {
  int64_t capture_id = 0;
  std::string trigger_id;
  std::string expression;
  int take = 0;
  CaptureStatus status = CaptureStatus::kFiring;  // complete | flagged | failed once done
  std::string sync;               // shutter | flash_window (config capture.sync)
  double spread_ms = -1;          // effective exposure spread, ms; -1 when feedback cannot measure.
                                  //   shutter sync: the X-sync range; flash_window: the flash's duration
                                  //   when every shutter held the whole flash, else the X-sync range
  double shutter_spread_ms = -1;  // range of the X-sync edges (when the shutters opened), ms
  nlohmann::json flash;           // flash_window: offset_ms (from t0), duration_ms, window_ms (every
                                  //   shutter open), planned_margin_ms, shutter; null otherwise
  bool retake_recommended = false;
  int verified = 0;
  int expected = 0;
  std::vector<std::string> flags;
  std::vector<std::string> errors;
  std::string folder;
  std::map<std::string, double> offsets_ms;  // per position: exposure minus the median exposure
  // Photos of earlier captures that came during this download (after their own download had given them
  // up), each downloaded into its own capture.
  std::vector<LateFile> late_files;
  nlohmann::json ToJson() const;
};

struct CalibrationReport {
  int64_t calibration_id = 0;
  int shots = 0;
  std::map<std::string, Store::Lag> lags;  // by position
  std::vector<std::string> problems;
  double max_stddev_ms = 0;
  nlohmann::json ToJson() const;
};

// Photos of the calibration target for the rig's geometric calibration (recon calibrate).
struct TargetCaptureReport {
  struct Placement {
    int pose = 0;
    int64_t capture_id = 0;
    CaptureStatus status = CaptureStatus::kFiring;
    std::string folder;
    int verified = 0, expected = 0;
  };
  std::vector<Placement> placements;
  nlohmann::json ToJson() const;
};

class CaptureController {
 public:
  CaptureController(const DaemonConfig& config, Hardware* hw, Store* store, Downloader* downloader, EventSink events);

  PreflightReport Preflight();
  // Fires `shots` test shots at once (no compensation), stores each body's median lag.
  Result<CalibrationReport> CalibrateLag(int shots);
  // Captures the calibration target in placements first .. first + count - 1 (the stage places it; an
  // operator moves it between one-placement calls). Placement 0 starts a new calibration run.
  Result<TargetCaptureReport> CaptureTarget(int first, int count) {
    return CaptureTarget(session::TargetKind::kSphere, first, count);
  }
  // ... of the target (placements) or of the intrinsics board (shots: the board held before a body at
  // a new tilt each time; recon calibrate-intrinsics). Shot / placement 0 starts a new run of its kind.
  Result<TargetCaptureReport> CaptureTarget(session::TargetKind kind, int first, int count);
  // Captures `expression` of the open session. `retake` allows a further take of a captured expression.
  Result<CaptureReport> Capture(const std::string& expression, bool retake);

  // Per position: the lag the next capture plans with (ms; calibrated, then tracked) and the last
  // exposure offset (ms).
  std::map<std::string, double> CurrentLags();
  // Per position: the tracked lag with its spread and shot counts (bodies seeded by a calibration).
  std::map<std::string, LagEstimate> LagEstimates();
  std::map<std::string, double> LastOffsets();
  void SetCompensation(bool on);
  // Pre-flight runs the USB recovery ladder on a body that does not answer (nullptr: it does not).
  void SetRecovery(RecoveryLadder* ladder) { recovery_ = ladder; }
  // A reloaded config's capture and pre-flight options. Call only while no rig operation runs (the
  // daemon holds its rig lock); the compensation toggle and the last offsets are kept.
  void Reconfigure(const CaptureOptions& capture, const PreflightOptions& preflight);
  bool compensation() const;

 private:
  struct Fired {
    int64_t capture_id = 0;
    CaptureRow row;
    std::vector<ImageRow> images;
    std::vector<MonoNs> exposure_ns;  // per rig index, 0 = no edge
    std::vector<std::string> flags;
    std::vector<std::string> errors;
    CaptureTiming timing;           // what Store::SetCaptureTiming stored (flags: those above)
    double planned_margin_ms = 0;   // flash_window: the strobe's planned margin either way
  };
  // Plans, records and fires one trigger; collects the X-sync edges. Does not download.
  Result<Fired> Fire(CaptureRow row, bool compensate);
  uint64_t CaptureBytes() const;
  std::string NextTriggerId();

  DaemonConfig config_;
  Hardware* hw_;
  RecoveryLadder* recovery_ = nullptr;
  Store* store_;
  Downloader* downloader_;
  EventSink events_;
  mutable std::mutex mu_;
  bool compensate_;
  std::map<std::string, double> last_offsets_;
  LagTracker lags_;  // guarded by mu_
  int trigger_seq_ = 0;
};

}  // namespace facerig::rigd
