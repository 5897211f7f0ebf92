// rigd's configuration file (config/rigd.json for the real rig, config/rigd-sim.json for the simulated
// one). Relative paths in it resolve against the daemon's state dir (--state-dir, default /var/lib/rigd),
// except `rig_file`, which resolves against the config file's folder.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/rig/rig_spec.h"
#include "rigd/config/config_extension.h"

namespace facerig::rigd {

// Which implementation drives each part of the rig. The built-in names are the real rig's; a plug-in
// backend (rigd/backend/rig_backend.h; "sim" when built with FACERIG_SIM_BACKEND) adds its own name.
struct BackendOptions {
  std::string camera = "gphoto2";  // "gphoto2" | a plug-in ("sim")
  std::string trigger = "gpio";    // "gpio" | "usb" | a plug-in
  std::string feedback = "gpio";   // "gpio" | "none" | a plug-in
  std::string stage = "none";      // what poses the subject: "none" (a person in the rig) | a plug-in
  bool verify_serial = true;       // refuse a body whose reported serial differs from the config
  std::string usb_control;         // USB recovery: "libusb" | "none" | a plug-in; "" = the camera's
                                   //   plug-in if it has one, else libusb (rigd/usb/port_control.h)
};

// The USB recovery ladder for a body that stops answering (rigd/usb/recovery.h).
struct UsbRecoveryOptions {
  bool enabled = true;           // false: such a body is only marked offline
  double power_off_ms = 1000;    // hub port power off time
  double reenumerate_s = 8;      // how long to wait for the body to come back after power-on
  double settle_ms = 500;        // after a reset, before reconnecting
};

// How the 68 exposures are synchronised.
//   shutter       the shutters themselves: releases compensated by the calibrated lags, spread = the range
//                 of the X-sync edges (the shot-to-shot jitter of the bodies is what is left);
//   flash_window  every body holds its shutter open for `flash_shutter` in a dark rig and the strobe fires
//                 where every planned window is open: the effective sync is the flash (flash_duration_ms),
//                 checked per body against its measured X-sync edge.
enum class SyncMode { kShutter, kFlashWindow };
const std::vector<std::string>& SyncModeNames();  // "shutter", "flash_window"

struct CaptureOptions {
  double spread_limit_ms = 5;        // a capture whose exposure spread exceeds this is flagged for retake
  double max_release_late_ms = 0.3;  // a release line set later than this after its deadline flags the capture
  double lead_ms = 30;               // time from planning to the earliest release, covers scheduling
  double pulse_ms = 40;              // release pulse width
  double feedback_timeout_ms = 800;  // wait for X-sync edges after the latest expected exposure
  double file_timeout_ms = 8000;     // wait for FILE_ADDED after the exposure
  bool compensate_lag = true;        // fire each camera at t0 - lag_i (false: all at once)
  bool realtime = true;              // SCHED_FIFO fire thread and mlockall (best effort, logged)
  int max_retakes = 3;               // retakes offered per expression before the console gives up
  int calibration_shots = 10;        // default N for calibrate-lag
  SyncMode sync = SyncMode::kShutter;
  std::string flash_shutter = "1/10";  // flash_window: shutterspeed pre-flight sets on every body
  double flash_duration_ms = 1.0;    // flash_window: the strobe's light pulse (t.1), the effective sync
  double flash_min_margin_sd = 4;    // flash_window: warn when the window's margin is below this many sd
                                     //   of the calibrated jitter (the shutter is too short for the bodies)
  DriveMode drive_mode = DriveMode::kViewfinder;  // set and verified on every body in pre-flight
  // libgphoto2 config (key -> value) that puts a body in each drive mode; pre-flight writes the entry of
  // drive_mode and reads every key back (a drive mode without an entry is a pre-flight problem).
  // Defaults for Canon EOS and Nikon bodies, whose live-view switch is the toggle "viewfinder" (labelled
  // "Canon EOS Viewfinder" / "Nikon Viewfinder" in `gphoto2 --list-config`). Mirror lock-up has no
  // default: on Canon EOS bodies it is a custom function set on the body itself (confirm it there and
  // give {"viewfinder": "0"}); Nikon bodies take {"viewfinder": "0", "exposuredelaymode": "On"}.
  std::map<std::string, std::map<std::string, std::string>> drive_mode_settings = {
      {"viewfinder", {{"viewfinder", "0"}}}, {"live_view", {{"viewfinder", "1"}}}};
  double mirror_settle_ms = 250;     // mirror_lockup: the mirror-raising press comes this long before the plan
  // Weight of each shot's measured lag (X-sync edge minus release) in the lag the rig plans with: the
  // plan follows about the last 1 / weight shots (rigd/capture/lag_tracker.h); 0 = calibration only.
  double lag_tracking_weight = 0.1;
};

struct DownloadOptions {
  int per_bus = 2;                   // concurrent transfers per USB bus
  int retries = 2;                   // re-reads of a file that fails its check
  bool delete_after_verify = true;   // free the card once the copy is verified on disk
  double min_mb_per_s = 2;           // a transfer slower than this flags the body's bus (slow_bus:N)
  // How long after its exposure a body's photo that missed capture.file_timeout_ms is still taken as that
  // exposure's (s; 0 = never): the body's next file is downloaded into the capture it belongs to, not the
  // one in progress (rigd/download/downloader.h, "Late photos").
  double late_photo_s = 120;
};

struct StorageOptions {
  std::filesystem::path root;        // session folders (absolute after loading)
  std::filesystem::path database;    // SQLite file (absolute after loading)
  double reserve_mb = 512;           // refuse to write below this much free space
};

struct PreflightOptions {
  double min_battery_percent = 30;
  double min_card_free_mb = 2000;
  std::vector<std::string> settings = {"iso", "shutterspeed", "aperture", "whitebalance", "imageformat"};
  int session_expressions = 20;      // disk space is checked for this many captures
  // Advise when the rig's USB buses carry unequal bytes per capture: below this fraction of the aggregate
  // bandwidth (UsbBalance: mean / busiest bus load) pre-flight names the busiest bus. 0 = never.
  double min_usb_balance = 0.95;
};

struct ControlOptions {
  std::filesystem::path socket;      // Unix socket path (absolute after loading)
  int socket_mode = 0660;            // file permissions of the socket
  bool tcp_enabled = false;          // optional loopback TCP listener
  int tcp_port = 7470;
  std::filesystem::path token_file;  // TCP clients must send this token (required when TCP is on)
  size_t max_line_bytes = 65536;     // longer requests are refused
  int max_connections = 32;          // open control connections; the next is refused with an error line
  double idle_timeout_s = 600;       // a connection silent this long (not subscribed) is closed
  size_t max_queued_bytes = 4000000; // "max_queued_mb": unread events per subscriber before it is dropped
  // Per connection (a bucket of that depth); faster clients are paced. A console needs a few a second;
  // 20 clients at 100/s (2000 requests/s) saturated a 2-core host: the operator's status p99 rose to
  // 54-67 ms (control_load_test), against 17 ms at 20/s.
  double max_requests_per_s = 20;
  int read_threads = 4;              // workers answering read commands (status, cameras, events, ...)
  int rig_threads = 2;               // workers running rig commands (capture, preflight, calibrate-*)
  int event_history = 10000;         // events kept for `subscribe` with since (resume after `lagged`)
  int max_unauthenticated = 4;       // "tcp.max_unauthenticated": TCP connections yet to send the token
  double handshake_timeout_s = 5;    // "tcp.handshake_timeout_s": the token must come within this
};

struct DaemonConfig {
  std::filesystem::path source;      // the file this came from
  std::filesystem::path state_dir;
  RigSpec rig;
  BackendOptions backends;
  CaptureOptions capture;
  DownloadOptions download;
  StorageOptions storage;
  PreflightOptions preflight;
  ControlOptions control;
  UsbRecoveryOptions usb_recovery;
  // Plug-in backends' own sections, by key (ConfigExtension::backend); present for every registered
  // plug-in (defaults when the file has no such section).
  std::map<std::string, std::shared_ptr<const ConfigSection>> sections;
  std::map<std::string, std::string> section_json;  // each one as written ("" if absent): what a reload compares

  // The section of plug-in `key` as its type; null when that plug-in is not registered.
  template <class T>
  const T* Section(const std::string& key) const {
    auto it = sections.find(key);
    return it == sections.end() ? nullptr : dynamic_cast<const T*>(it->second.get());
  }
};

// Loads and validates `file`; every problem is reported at once with line and field.
Result<DaemonConfig> LoadDaemonConfig(const std::filesystem::path& file, const std::filesystem::path& state_dir);

}  // namespace facerig::rigd
