#include "rigd/capture/capture_controller.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <future>
#include <set>

#include "common/base/log.h"
#include "common/base/stats.h"
#include "common/fs/atomic_file.h"
#include "common/fs/names.h"

namespace facerig::rigd {
namespace fs = std::filesystem;

nlohmann::json PreflightReport::ToJson() const {
  nlohmann::json p = nlohmann::json::array();
  for (const auto& x : problems) p.push_back({{"camera", x.camera}, {"problem", x.problem}, {"fix", x.fix}});
  return {{"ok", ok}, {"cameras_ready", cameras_ready}, {"problems", p}, {"advice", advice}};
}

nlohmann::json CaptureReport::ToJson() const {
  nlohmann::json late = nlohmann::json::array();
  for (const LateFile& l : late_files) {
    late.push_back(
        {{"capture_id", l.capture_id}, {"camera", l.position}, {"card_name", l.card_name}, {"verified", l.verified}});
  }
  return {{"capture_id", capture_id},
          {"trigger_id", trigger_id},
          {"expression", expression},
          {"take", take},
          {"status", status},
          {"spread_ms", spread_ms},
          {"retake_recommended", retake_recommended},
          {"verified", verified},
          {"expected", expected},
          {"flags", flags},
          {"errors", errors},
          {"folder", folder},
          {"offsets_ms", offsets_ms},
          {"flag_details", session::FlagDetails(flags)},
          {"sync", sync},
          {"shutter_spread_ms", shutter_spread_ms},
          {"flash", flash},
          {"late_files", late}};
}

nlohmann::json CalibrationReport::ToJson() const {
  nlohmann::json l = nlohmann::json::object();
  for (const auto& [pos, lag] : lags) l[pos] = {{"lag_ms", lag.lag_ms}, {"stddev_ms", lag.stddev_ms}, {"samples", lag.samples}};
  return {{"calibration_id", calibration_id}, {"shots", shots}, {"lags", l}, {"problems", problems},
          {"max_stddev_ms", max_stddev_ms}};
}

CaptureController::CaptureController(const DaemonConfig& config, Hardware* hw, Store* store, Downloader* downloader,
                                     EventSink events)
    : config_(config),
      hw_(hw),
      store_(store),
      downloader_(downloader),
      events_(std::move(events)),
      compensate_(config.capture.compensate_lag),
      lags_(config.capture.lag_tracking_weight) {}

void CaptureController::SetCompensation(bool on) {
  std::lock_guard lock(mu_);
  compensate_ = on;
}
void CaptureController::Reconfigure(const CaptureOptions& capture, const PreflightOptions& preflight) {
  std::lock_guard lock(mu_);
  if (capture.drive_mode != config_.capture.drive_mode) lags_.Clear();  // another mode, other lags
  lags_.set_alpha(capture.lag_tracking_weight);
  config_.capture = capture;
  config_.preflight = preflight;
}

bool CaptureController::compensation() const {
  std::lock_guard lock(mu_);
  return compensate_;
}

uint64_t CaptureController::CaptureBytes() const {
  const double scale = hw_->image_bytes_scale;
  double b = 0;
  for (const auto& c : config_.rig.cameras) b += config_.rig.ModelOf(c).jpeg_mb * 1e6 * scale;
  return static_cast<uint64_t>(b);
}

std::string CaptureController::NextTriggerId() {
  std::lock_guard lock(mu_);
  return fmt::format("T{}-{:04d}-{:x}", WallNowCompact(), ++trigger_seq_, static_cast<uint64_t>(NowMono()) & 0xFFFFF);
}

PreflightReport CaptureController::Preflight() {
  PreflightReport r;
  const auto& p = config_.preflight;
  std::vector<std::future<Result<CameraStatus>>> futs;
  for (auto& w : hw_->cameras) {
    futs.push_back(std::async(std::launch::async, [this, &w]() -> Result<CameraStatus> {
      auto s = w->RefreshStatus();
      if (s.ok() || !recovery_ || w->Snapshot().state == CameraState::kRefused) return s;
      if (!IsTransportError(s.error())) return s;
      // A body that does not answer: reset, power-cycle its hub port, else quarantine (named below).
      RecoveryOutcome o = recovery_->Recover(*w, s.error().ToString());
      if (o == RecoveryOutcome::kReset || o == RecoveryOutcome::kPowerCycle) return w->RefreshStatus();
      return s;
    }));
  }
  std::vector<std::optional<CameraStatus>> st(hw_->cameras.size());
  for (size_t i = 0; i < futs.size(); ++i) {
    auto s = futs[i].get();
    const CameraSpec& spec = hw_->cameras[i]->spec();
    if (!s.ok()) {
      CameraSnapshot snap = hw_->cameras[i]->Snapshot();
      std::string fix = snap.state == CameraState::kRefused
                            ? "check which body is on this port; fix the cable or the serial in rig.json"
                        : snap.state == CameraState::kQuarantined
                            ? fmt::format("quarantined after a USB reset and a hub port power cycle: check the body's "
                                          "battery, its cable and hub on {} (bus {}), then run pre-flight again",
                                          spec.usb_port, spec.usb_bus)
                            : fmt::format("check power and the USB cable on {} (bus {})", spec.usb_port, spec.usb_bus);
      r.problems.push_back({spec.position,
                            snap.state == CameraState::kQuarantined ? "quarantined: " + s.error().ToString()
                                                                      : s.error().ToString(),
                            fix});
      continue;
    }
    st[i] = *s;
    ++r.cameras_ready;
    if (s->battery_percent >= 0 && s->battery_percent < p.min_battery_percent) {
      r.problems.push_back({spec.position, fmt::format("battery {:.0f}% is below {:.0f}%", s->battery_percent,
                                                       p.min_battery_percent),
                            "swap the battery or connect the dummy battery supply"});
    }
    if (s->card_free_mb >= 0 && s->card_free_mb < p.min_card_free_mb) {
      r.problems.push_back({spec.position, fmt::format("card has {:.0f} MB free, needs {:.0f} MB", s->card_free_mb,
                                                       p.min_card_free_mb),
                            "download and format the card, or insert an empty one"});
    }
  }
  // The drive mode (and, for flash-window sync, the long shutter) on every body that answered: written
  // through the camera's config, then read back.
  std::map<std::string, std::string> wanted;
  if (auto it = config_.capture.drive_mode_settings.find(DriveModeName(config_.capture.drive_mode));
      it != config_.capture.drive_mode_settings.end()) {
    wanted = it->second;
  } else {
    r.problems.push_back({"",
                          fmt::format("drive mode {} has no libgphoto2 settings to set and check",
                                      DriveModeName(config_.capture.drive_mode)),
                          fmt::format("give capture.drive_mode_settings.{} for these bodies (gphoto2 --list-config; "
                                      "Canon EOS: mirror lock-up is a custom function on the body, confirm it there "
                                      "and give {{\"viewfinder\": \"0\"}}; Nikon: {{\"exposuredelaymode\": \"On\"}})",
                                      DriveModeName(config_.capture.drive_mode))});
  }
  if (config_.capture.sync == SyncMode::kFlashWindow) wanted["shutterspeed"] = config_.capture.flash_shutter;
  if (!wanted.empty()) {
    // Every body at once, as the status refresh above: set, then read back.
    std::vector<std::future<Result<CameraStatus>>> sets(hw_->cameras.size());
    for (size_t i = 0; i < hw_->cameras.size(); ++i) {
      if (!st[i]) continue;
      sets[i] = std::async(std::launch::async, [&wanted, w = hw_->cameras[i].get()]() -> Result<CameraStatus> {
        Status set = w->Post([&wanted](Camera& c) -> Status {
                        for (const auto& [key, value] : wanted) FR_RETURN_IF_ERROR(c.SetSetting(key, value));
                        return OkStatus();
                      }).get();
        w->Note(set);
        if (!set.ok()) return set.error();
        return w->RefreshStatus();
      });
    }
    for (size_t i = 0; i < hw_->cameras.size(); ++i) {
      if (!st[i]) continue;
      const std::string& pos = hw_->cameras[i]->spec().position;
      auto again = sets[i].get();
      if (!again.ok()) {
        r.problems.push_back({pos, "cannot set the drive mode / shutter: " + again.error().ToString(),
                              "check capture.drive_mode_settings and capture.flash_shutter against this body's "
                              "config names (gphoto2 --list-config)"});
        continue;
      }
      st[i] = *again;
      for (const auto& [key, value] : wanted) {
        auto got = again->settings.find(key);
        if (got == again->settings.end() || got->second != value) {
          r.problems.push_back({pos, fmt::format("{} reads back as '{}', not '{}'", key,
                                                 got == again->settings.end() ? "(unset)" : got->second, value),
                                fmt::format("set {} on the body by hand, or fix capture.{}", key,
                                            key == "shutterspeed" ? "flash_shutter" : "drive_mode_settings")});
        }
      }
    }
  }
  // Identical exposure settings: the majority value is the reference.
  for (const std::string& key : p.settings) {
    std::map<std::string, int> votes;
    for (const auto& s : st) {
      if (s) votes[s->settings.count(key) ? s->settings.at(key) : "(unset)"]++;
    }
    if (votes.size() <= 1) continue;
    std::string ref = std::max_element(votes.begin(), votes.end(), [](auto& a, auto& b) { return a.second < b.second; })->first;
    for (size_t i = 0; i < st.size(); ++i) {
      if (!st[i]) continue;
      std::string v = st[i]->settings.count(key) ? st[i]->settings.at(key) : "(unset)";
      if (v != ref) {
        r.problems.push_back({hw_->cameras[i]->spec().position, fmt::format("{} is {}, the rig uses {}", key, v, ref),
                              fmt::format("set {} to {} on this body", key, ref)});
      }
    }
  }
  // Host disk for the whole session.
  uint64_t need = CaptureBytes() * static_cast<uint64_t>(p.session_expressions) +
                  static_cast<uint64_t>(config_.storage.reserve_mb * 1e6);
  auto free_b = hw_->free_space(config_.storage.root);
  if (!free_b.ok() || *free_b < need) {
    r.problems.push_back({"", free_b.ok() ? fmt::format("{} MB free under {}, a session needs {} MB (with reserve)",
                                                        *free_b / 1000000, config_.storage.root.string(), need / 1000000)
                                          : free_b.error().ToString(),
                          "free space or point storage.root at a larger disk"});
  }
  // The buses' share of a capture's bytes: a download ends with its busiest bus.
  if (auto loads = UsbBusLoads(config_.rig); loads.size() > 1 && UsbBalance(loads) < p.min_usb_balance) {
    auto by_mb = [](const UsbBusLoad& x, const UsbBusLoad& y) { return x.mb < y.mb; };
    const auto busiest = std::max_element(loads.begin(), loads.end(), by_mb);  // the first of equals
    const auto lightest = std::min_element(loads.begin(), loads.end(), by_mb);
    const double balance = UsbBalance(loads);
    r.advice.push_back(fmt::format(
        "USB bus {} carries {:.0f} MB per capture ({} bodies), the buses' mean is {:.0f} MB: downloads can use at most "
        "{:.0f} % of the aggregate bus bandwidth (preflight.min_usb_balance {:.2f}); move a body from bus {} to bus {} "
        "({:.0f} MB)",
        busiest->bus, busiest->mb, busiest->cameras, balance * busiest->mb, 100 * balance, p.min_usb_balance,
        busiest->bus, lightest->bus, lightest->mb));
  }
  r.ok = r.problems.empty();
  if (r.ok && hw_->trigger) (void)hw_->trigger->SetFocus(true);  // keep the bodies awake for the session
  return r;
}

Result<CaptureController::Fired> CaptureController::Fire(CaptureRow row, bool compensate) {
  const auto& cams = hw_->cameras;
  const int n = static_cast<int>(cams.size());
  FR_ASSIGN_OR_RETURN(auto calib, store_->LatestCalibration());
  std::vector<double> lag(n);
  double max_lag = 0, max_sd = 0;  // ms; max_sd: the largest jitter of a calibrated (and tracked) body
  {
    std::lock_guard lock(mu_);
    for (int i = 0; i < n; ++i) {
      const CameraSpec& s = cams[i]->spec();
      auto it = calib.second.find(s.serial);
      lag[i] = config_.rig.ModelOf(s).nominal_lag_ms;
      if (it == calib.second.end()) continue;
      lags_.Seed(calib.first, s.serial, it->second.lag_ms, it->second.stddev_ms, it->second.samples);
      const LagEstimate e = *lags_.Get(s.serial);
      lag[i] = e.lag_ms;
      max_sd = std::max(max_sd, e.stddev_ms);
    }
  }
  for (int i = 0; i < n; ++i) max_lag = std::max(max_lag, lag[i]);
  const bool flash = config_.capture.sync == SyncMode::kFlashWindow;
  const double shutter_ms = ShutterSpeedSeconds(config_.capture.flash_shutter).value_or(0.1) * 1e3;
  const double flash_ms = config_.capture.flash_duration_ms;
  Fired f;
  row.wall_time = WallNowIso8601();
  row.status = CaptureStatus::kFiring;
  row.sync = flash ? "flash_window" : "shutter";
  std::vector<ImageRow> images(n);
  std::vector<Release> plan;
  std::vector<int> plan_index(n, -1);
  for (int i = 0; i < n; ++i) {
    images[i].camera_index = i;
    images[i].serial = cams[i]->spec().serial;
    images[i].position = cams[i]->spec().position;
  }
  // Every body is fired, even one that does not answer over USB (its line may work); its image is
  // then missing if it does not deliver. The records exist before the shutters fire.
  FR_ASSIGN_OR_RETURN(f.capture_id, store_->CreateCapture(row, images));
  row.id = f.capture_id;
  if (config_.capture.drive_mode == DriveMode::kMirrorLockup) {
    // Mirror lock-up: one press raises every mirror, the exposing press follows once the mirror's
    // vibration has died down.
    std::vector<Release> raise;
    MonoNs at = NowMono() + MsToNs(config_.capture.lead_ms);
    for (int i = 0; i < n; ++i) raise.push_back({i, at});
    FR_ASSIGN_OR_RETURN(FireResult up, hw_->trigger->Fire(raise));
    (void)up;
    SleepUntilMono(NowMono() + MsToNs(config_.capture.mirror_settle_ms));
  }
  // Plan only now: the SQLite commit above may take longer than the lead time.
  MonoNs t0 = NowMono() + MsToNs(config_.capture.lead_ms + max_lag);
  for (int i = 0; i < n; ++i) images[i].planned_release_ns = t0 - MsToNs(compensate ? lag[i] : max_lag);
  for (int i = 0; i < n; ++i) {
    plan_index[i] = static_cast<int>(plan.size());
    plan.push_back({i, images[i].planned_release_ns});
  }
  FirePlan fire_plan(plan);
  if (flash) {
    // Each body's shutter is planned open over [release_i + lag_i, + shutter]; the strobe goes in the
    // middle of the window all of them share, so that the jitter may move each opening either way.
    double open_max = -1e300, close_min = 1e300;
    for (int i = 0; i < n; ++i) {
      double open = NsToMs(images[i].planned_release_ns - t0) + lag[i];
      open_max = std::max(open_max, open);
      close_min = std::min(close_min, open + shutter_ms);
    }
    const double planned_margin_ms = 0.5 * (close_min - open_max - flash_ms);
    f.planned_margin_ms = planned_margin_ms;
    fire_plan.strobe_ns = t0 + MsToNs(open_max + planned_margin_ms);
    if (planned_margin_ms <= 0 || (max_sd > 0 && planned_margin_ms < config_.capture.flash_min_margin_sd * max_sd)) {
      std::string msg = fmt::format(
          "flash window margin {:.1f} ms is {:.1f} sd of the bodies' measured jitter ({:.2f} ms): some shutters "
          "may miss the flash; lengthen capture.flash_shutter ({})",
          planned_margin_ms, max_sd > 0 ? planned_margin_ms / max_sd : 0.0, max_sd, config_.capture.flash_shutter);
      store_->LogEvent("flash_margin", "", f.capture_id, msg);
      f.errors.push_back(msg);
    }
  }
  hw_->feedback->Flush();
  FR_ASSIGN_OR_RETURN(FireResult fired, hw_->trigger->Fire(fire_plan));
  if (fired.shift_ns > 0) {
    store_->LogEvent("plan_shifted", "", f.capture_id,
                     fmt::format("the host stalled before firing; plan shifted by {:.2f} ms", NsToMs(fired.shift_ns)));
    t0 += fired.shift_ns;
    for (auto& p : plan) p.at_ns += fired.shift_ns;
    for (int i = 0; i < n; ++i) images[i].planned_release_ns += fired.shift_ns;
  }
  row.t0_ns = t0;
  FR_RETURN_IF_ERROR(store_->SetCaptureT0(f.capture_id, t0));
  MonoNs worst = 0;
  int worst_i = 0;
  for (int i = 0; i < n; ++i) {
    MonoNs late = fired.fired_ns[plan_index[i]] ? fired.fired_ns[plan_index[i]] - plan[plan_index[i]].at_ns : 0;
    if (late > worst) worst = late, worst_i = i;
  }
  if (worst > MsToNs(config_.capture.max_release_late_ms)) {
    // The host stalled the fire thread mid-plan (seen on VMs): the exposures are no longer where the
    // plan put them, so the capture is flagged for a retake whatever its measured spread.
    std::string msg = fmt::format("release line of {} set {:.2f} ms after its deadline (host stall)",
                                  images[worst_i].position, NsToMs(worst));
    store_->LogEvent("late_release", images[worst_i].position, f.capture_id, msg);
    f.flags.push_back(CaptureFlag::Camera(FlagKind::kLateRelease, images[worst_i].position).ToString());
    f.errors.push_back(msg);
  }
  if (flash && !fired.strobe_fired_ns) {
    std::string msg = "the strobe did not fire: " + fired.strobe_error;
    store_->LogEvent("strobe_failed", "", f.capture_id, msg);
    f.flags.push_back(CaptureFlag::Capture(FlagKind::kStrobeFailed).ToString());
    f.errors.push_back(msg);
  }
  std::set<int> expect;
  for (int i = 0; i < n; ++i) {
    if (fired.fired_ns[plan_index[i]]) expect.insert(i);
    else f.errors.push_back(fmt::format("{}: not fired: {}", images[i].position, fired.errors[plan_index[i]]));
  }
  f.exposure_ns.assign(n, 0);
  CaptureTiming& timing = f.timing;
  timing.sync = row.sync;
  if (hw_->feedback->measures()) {
    MonoNs deadline = t0 + MsToNs(config_.capture.feedback_timeout_ms);
    std::vector<Edge> edges = hw_->feedback->Collect(expect, deadline);
    std::vector<int> count(n, 0);
    for (const Edge& e : edges) {
      if (e.camera < 0 || e.camera >= n) continue;
      if (count[e.camera]++ == 0) f.exposure_ns[e.camera] = e.time_ns;
    }
    for (int i = 0; i < n; ++i) {
      if (count[i] > 1) f.flags.push_back(CaptureFlag::Camera(FlagKind::kDoubleXsync, images[i].position).ToString());
      if (expect.count(i) && count[i] == 0) {
        f.flags.push_back(CaptureFlag::Camera(FlagKind::kNoExposure, images[i].position).ToString());
        f.errors.push_back(fmt::format("{}: no X-sync edge within {:.0f} ms (missed trigger or body off)",
                                       images[i].position, config_.capture.feedback_timeout_ms));
      }
    }
    std::vector<double> ex_ms;
    for (int i = 0; i < n; ++i) {
      if (f.exposure_ns[i]) ex_ms.push_back(NsToMs(f.exposure_ns[i] - t0));
    }
    if (!ex_ms.empty()) {
      auto [mn, mx] = std::minmax_element(ex_ms.begin(), ex_ms.end());
      timing.shutter_spread_ms = *mx - *mn;
      double med = Median(ex_ms);
      std::lock_guard lock(mu_);
      for (int i = 0; i < n; ++i) {
        if (!f.exposure_ns[i]) continue;
        last_offsets_[images[i].position] = NsToMs(f.exposure_ns[i] - t0) - med;
        // This shot's lag: its X-sync edge from the instant its release line was set.
        if (count[i] == 1 && fired.fired_ns[plan_index[i]]) {
          lags_.Observe(images[i].serial, NsToMs(f.exposure_ns[i] - fired.fired_ns[plan_index[i]]));
        }
      }
    }
    timing.spread_ms = timing.shutter_spread_ms;
    if (flash && fired.strobe_fired_ns && !ex_ms.empty()) {
      // The flash lit [s, s + flash] on the rig; a body saw it whole iff its shutter, open from its
      // X-sync edge for the set shutter time, held that interval.
      const MonoNs s = fired.strobe_fired_ns, s_end = s + MsToNs(flash_ms);
      MonoNs open_max = 0, close_min = INT64_MAX;
      bool all_saw_it = true;
      for (int i = 0; i < n; ++i) {
        if (!f.exposure_ns[i]) continue;
        MonoNs open = f.exposure_ns[i], close = open + MsToNs(shutter_ms);
        open_max = std::max(open_max, open);
        close_min = std::min(close_min, close);
        if (open > s || close < s_end) {
          all_saw_it = false;
          f.flags.push_back(CaptureFlag::Camera(FlagKind::kFlashMissed, images[i].position).ToString());
          f.errors.push_back(fmt::format("{}: shutter open {:+.1f} .. {:+.1f} ms from the flash: it missed the flash "
                                         "(lengthen capture.flash_shutter or calibrate-lag)",
                                         images[i].position, NsToMs(open - s), NsToMs(close - s)));
        }
      }
      timing.flash_ns = s;
      timing.flash_window_ms = NsToMs(close_min - open_max);
      // Every frame saw the same flash: the effective exposure spread is the flash itself.
      if (all_saw_it) timing.spread_ms = flash_ms;
    }
    if (timing.spread_ms > config_.capture.spread_limit_ms) {
      f.flags.insert(f.flags.begin(), CaptureFlag::Capture(FlagKind::kSpread).ToString());
      f.errors.push_back(fmt::format("exposure spread {:.2f} ms is over the {:.1f} ms limit", timing.spread_ms,
                                     config_.capture.spread_limit_ms));
    }
  }
  timing.flags = session::JoinFlags(f.flags);
  for (int i = 0; i < n; ++i) {
    images[i].fired_ns = fired.fired_ns[plan_index[i]];
    images[i].exposure_ns = f.exposure_ns[i];
  }
  FR_ASSIGN_OR_RETURN(auto rows, store_->ImagesOf(f.capture_id));
  std::vector<session::ImageTiming> image_timing;
  for (auto& r : rows) {
    r.planned_release_ns = images[r.camera_index].planned_release_ns;
    r.fired_ns = images[r.camera_index].fired_ns;
    r.exposure_ns = images[r.camera_index].exposure_ns;
    image_timing.push_back({r.id, r.planned_release_ns, r.fired_ns, r.exposure_ns});
  }
  // The verdict is durable before a single file moves (a crash from here on keeps it).
  FR_RETURN_IF_ERROR(store_->RecordFired(f.capture_id, timing, image_timing));
  f.images = std::move(rows);
  f.row = row;
  return f;
}

Result<CaptureReport> CaptureController::Capture(const std::string& expression, bool retake) {
  FR_RETURN_IF_ERROR(CheckSafeName(expression, "expression"));
  FR_ASSIGN_OR_RETURN(auto session, store_->OpenSession());
  if (!session) return MakeError(ErrorCode::kFailedPrecondition, "no open session (rigctl session start SUBJECT)");
  FR_ASSIGN_OR_RETURN(auto exprs, store_->Expressions(session->id));
  auto it = std::find_if(exprs.begin(), exprs.end(), [&](const ExpressionInfo& e) { return e.name == expression; });
  if (it == exprs.end()) {
    return MakeError(ErrorCode::kNotFound, fmt::format("'{}' is not in this session's protocol", expression));
  }
  if (it->takes > 0 && !retake) {
    return MakeError(ErrorCode::kAlreadyExists,
                     fmt::format("{} has {} take(s) already; use retake for another", expression, it->takes));
  }
  // Never fire without room for the files: nothing would be lost, but nothing could be saved either.
  auto free_b = hw_->free_space(config_.storage.root);
  uint64_t need = CaptureBytes() + static_cast<uint64_t>(config_.storage.reserve_mb * 1e6);
  if (!free_b.ok() || *free_b < need) {
    std::string msg = free_b.ok() ? fmt::format("host disk full: {} MB free under {}, a capture needs {} MB with the "
                                                "reserve; not firing",
                                                *free_b / 1000000, config_.storage.root.string(), need / 1000000)
                                  : free_b.error().ToString();
    store_->LogEvent("capture_refused", "", 0, msg);
    return MakeError(ErrorCode::kResourceExhausted, msg);
  }
  CaptureRow row;
  row.session_id = session->id;
  row.expression_id = it->id;
  row.expression = expression;
  row.kind = "subject";
  row.take = it->takes + 1;
  row.trigger_id = NextTriggerId();
  row.folder = Layout::CaptureDir(session->folder, it->ordinal, expression, row.take).string();
  hw_->stage->Pose(session->subject_code, expression);
  if (events_) events_({{"event", "capture_start"}, {"expression", expression}, {"take", row.take}});
  FR_ASSIGN_OR_RETURN(Fired f, Fire(row, compensation()));
  MonoNs file_deadline = f.row.t0_ns + MsToNs(config_.capture.file_timeout_ms);
  DownloadResult d = downloader_->FetchCapture(f.row, f.images, file_deadline);

  CaptureReport rep;
  rep.capture_id = f.capture_id;
  rep.trigger_id = row.trigger_id;
  rep.expression = expression;
  rep.take = row.take;
  rep.spread_ms = f.timing.spread_ms;
  rep.folder = row.folder;
  rep.late_files = d.late_files;
  rep.expected = d.total;
  rep.verified = d.verified;
  rep.flags = f.flags;
  rep.errors = f.errors;
  rep.sync = f.row.sync;
  rep.shutter_spread_ms = f.timing.shutter_spread_ms;
  if (f.timing.flash_ns) {
    rep.flash = {{"offset_ms", NsToMs(f.timing.flash_ns - f.row.t0_ns)},
                 {"duration_ms", config_.capture.flash_duration_ms},
                 {"window_ms", f.timing.flash_window_ms},
                 {"planned_margin_ms", f.planned_margin_ms},
                 {"shutter", config_.capture.flash_shutter}};
  }
  if (rep.spread_ms < 0) rep.flags.push_back(CaptureFlag::Capture(FlagKind::kSpreadUnmeasured).ToString());
  rep.flags.insert(rep.flags.end(), d.flags.begin(), d.flags.end());
  rep.errors.insert(rep.errors.end(), d.errors.begin(), d.errors.end());
  rep.status = session::DeriveCaptureStatus(d.verified, d.total, rep.flags);
  rep.retake_recommended = rep.status != CaptureStatus::kComplete;
  {
    std::lock_guard lock(mu_);
    for (const auto& [k, v] : last_offsets_) rep.offsets_ms[k] = v;
  }
  FR_RETURN_IF_ERROR(store_->FinishCapture(f.capture_id, rep.status, rep.spread_ms, session::JoinFlags(rep.flags)));
  FR_RETURN_IF_ERROR(store_->SetExpressionStatus(it->id, session::ExpressionStatusOf(rep.status)));
  // SQLite is the capture's one record (rigctl capture-info, recon); the folder holds the photos and,
  // from a stage with ground truth, truth/.
  if (hw_->stage->has_truth()) {
    // The simulator's ground truth of exactly this capture, beside its images.
    if (Status st = hw_->stage->ExportTruth(Layout::TruthDir(row.folder)); !st.ok()) {
      rep.errors.push_back("ground truth: " + st.error().ToString());
    }
  }
  store_->LogEvent("capture", "", f.capture_id,
                   fmt::format("{} take {}: {} ({}/{} verified, spread {:.2f} ms)", expression, rep.take,
                               session::CaptureStatusName(rep.status), rep.verified, rep.expected, rep.spread_ms));
  if (events_) events_({{"event", "capture_done"}, {"report", rep.ToJson()}});
  return rep;
}

Result<CalibrationReport> CaptureController::CalibrateLag(int shots) {
  if (shots < 1 || shots > 1000) return MakeError(ErrorCode::kInvalidArgument, "shots must be 1..1000");
  if (!hw_->feedback->measures()) {
    return MakeError(ErrorCode::kFailedPrecondition, "calibrate-lag needs exposure feedback (backends.feedback)");
  }
  (void)hw_->trigger->SetFocus(true);
  hw_->stage->Pose("", "");  // test shots of the empty rig
  const int n = static_cast<int>(hw_->cameras.size());
  std::vector<std::vector<double>> samples(n);
  CalibrationReport rep;
  rep.shots = shots;
  for (int k = 0; k < shots; ++k) {
    CaptureRow row;
    row.kind = "calibration";
    row.trigger_id = NextTriggerId();
    row.folder = Layout::LagCalibrationDir(config_.storage.root, row.trigger_id).string();
    FR_ASSIGN_OR_RETURN(Fired f, Fire(row, /*compensate=*/false));
    for (const auto& img : f.images) {
      if (img.exposure_ns && img.fired_ns) samples[img.camera_index].push_back(NsToMs(img.exposure_ns - img.fired_ns));
    }
    // The test shots land on the cards too: fetch them (keeps the cards and the event queues clean).
    DownloadResult d = downloader_->FetchCapture(f.row, f.images, f.row.t0_ns + MsToNs(config_.capture.file_timeout_ms));
    FR_RETURN_IF_ERROR(store_->FinishCapture(f.capture_id, session::DeriveCaptureStatus(d.verified, d.total, d.flags),
                                             f.timing.spread_ms, session::JoinFlags(d.flags)));
    if (events_) events_({{"event", "calibration_shot"}, {"shot", k + 1}, {"of", shots}});
  }
  std::map<std::string, Store::Lag> by_serial;
  for (int i = 0; i < n; ++i) {
    const CameraSpec& s = hw_->cameras[i]->spec();
    if (samples[i].size() < static_cast<size_t>(std::max(1, shots / 2))) {
      rep.problems.push_back(fmt::format("{}: only {} of {} shots seen; keeps its previous lag", s.position,
                                         samples[i].size(), shots));
      continue;
    }
    double med = Median(samples[i]);
    double var = 0;
    for (double x : samples[i]) var += (x - med) * (x - med);
    Store::Lag lag{med, std::sqrt(var / samples[i].size()), static_cast<int>(samples[i].size())};
    by_serial[s.serial] = lag;
    rep.lags[s.position] = lag;
    rep.max_stddev_ms = std::max(rep.max_stddev_ms, lag.stddev_ms);
  }
  // Bodies without enough samples keep the previous calibration's value.
  FR_ASSIGN_OR_RETURN(auto prev, store_->LatestCalibration());
  for (const auto& [serial, lag] : prev.second) by_serial.emplace(serial, lag);
  FR_ASSIGN_OR_RETURN(rep.calibration_id, store_->SaveCalibration(shots, by_serial));
  store_->LogEvent("calibrate_lag", "", 0, fmt::format("{} shots, {} bodies, max sd {:.3f} ms", shots,
                                                       rep.lags.size(), rep.max_stddev_ms));
  return rep;
}

nlohmann::json TargetCaptureReport::ToJson() const {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& p : placements) {
    a.push_back({{"pose", p.pose}, {"capture_id", p.capture_id}, {"status", p.status}, {"folder", p.folder},
                 {"verified", p.verified}, {"expected", p.expected}});
  }
  return {{"placements", a}};
}

Result<TargetCaptureReport> CaptureController::CaptureTarget(session::TargetKind kind, int first, int count) {
  const bool board = kind == session::TargetKind::kBoard;
  if (kind == session::TargetKind::kNone)
    return MakeError(ErrorCode::kInvalidArgument, "a target capture needs a target");
  const char* command = board ? "calibrate-intrinsics" : "calibrate-rig";
  const char* unit = board ? "shot" : "placement";
  if (first < 0 || first > 99 || count < 1 || count > 100) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: first must be 0..99 and {}s 1..100", command, unit));
  }
  auto free_b = hw_->free_space(config_.storage.root);
  uint64_t need = CaptureBytes() * static_cast<uint64_t>(count) + static_cast<uint64_t>(config_.storage.reserve_mb * 1e6);
  if (!free_b.ok() || *free_b < need) {
    return MakeError(ErrorCode::kResourceExhausted,
                     fmt::format("host disk: {} {} captures need {} MB with the reserve under {}; not firing", count,
                                 board ? "board" : "target", need / 1000000, config_.storage.root.string()));
  }
  TargetCaptureReport rep;
  for (int k = first; k < first + count; ++k) {
    if (board) {
      hw_->stage->PoseBoard(k);
    } else {
      hw_->stage->PoseTarget(k);
    }
    if (events_) events_({{"event", "target_capture_start"}, {"target", session::TargetKindName(kind)}, {"pose", k}});
    CaptureRow row;
    row.kind = "calibration";
    row.target = kind;
    row.target_pose = k;
    row.trigger_id = NextTriggerId();
    row.folder = (board ? Layout::BoardCaptureDir(config_.storage.root, row.trigger_id)
                        : Layout::TargetCaptureDir(config_.storage.root, row.trigger_id))
                     .string();
    FR_ASSIGN_OR_RETURN(Fired f, Fire(row, compensation()));
    DownloadResult d = downloader_->FetchCapture(f.row, f.images, f.row.t0_ns + MsToNs(config_.capture.file_timeout_ms));
    const CaptureStatus status = session::DeriveCaptureStatus(d.verified, d.total, d.flags);
    FR_RETURN_IF_ERROR(store_->FinishCapture(f.capture_id, status, f.timing.spread_ms, session::JoinFlags(d.flags)));
    if (hw_->stage->has_truth()) {
      if (Status st = hw_->stage->ExportTruth(Layout::TruthDir(row.folder)); !st.ok()) {
        Logger("rigd.capture")->warn("target ground truth: {}", st.error().ToString());
      }
    }
    rep.placements.push_back({k, f.capture_id, status, row.folder, d.verified, d.total});
    store_->LogEvent(
        board ? "board_capture" : "target_capture", "", f.capture_id,
        fmt::format("{} {}: {} ({}/{} verified)", unit, k, session::CaptureStatusName(status), d.verified, d.total));
    if (events_) events_({{"event", "target_capture_done"}, {"pose", k}, {"status", status}});
  }
  return rep;
}

std::map<std::string, double> CaptureController::CurrentLags() {
  std::map<std::string, double> out;
  auto calib = store_->LatestCalibration();
  const auto tracked = LagEstimates();
  for (const auto& w : hw_->cameras) {
    const CameraSpec& s = w->spec();
    if (auto t = tracked.find(s.position);
        t != tracked.end() && calib.ok() && t->second.calibration_id == calib->first) {
      out[s.position] = t->second.lag_ms;
    } else if (calib.ok() && calib->second.count(s.serial)) {
      out[s.position] = calib->second.at(s.serial).lag_ms;
    }
  }
  return out;
}

std::map<std::string, LagEstimate> CaptureController::LagEstimates() {
  std::lock_guard lock(mu_);
  std::map<std::string, LagEstimate> out;
  for (const auto& w : hw_->cameras) {
    if (auto e = lags_.Get(w->spec().serial)) out[w->spec().position] = *e;
  }
  return out;
}

std::map<std::string, double> CaptureController::LastOffsets() {
  std::lock_guard lock(mu_);
  return last_offsets_;
}

}  // namespace facerig::rigd
