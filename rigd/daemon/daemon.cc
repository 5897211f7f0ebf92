#include "rigd/daemon/daemon.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <utility>
#include <boost/asio.hpp>
#include <csignal>
#include <iostream>
#include <sys/stat.h>

#include "common/base/log.h"
#include "common/fs/atomic_file.h"
#include "common/fs/names.h"
#include "rigd/capture/capture_controller.h"
#include "rigd/control/control_server.h"

namespace facerig::rigd {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

Response FromError(const Error& e) { return Response::Error(e.ToString()); }

#define ARG_OR_RESPOND(lhs, expr)        \
  auto FR_CONCAT(a_, __LINE__) = (expr); \
  if (!FR_CONCAT(a_, __LINE__).ok()) return FromError(FR_CONCAT(a_, __LINE__).error()); \
  lhs = std::move(FR_CONCAT(a_, __LINE__)).value()

class Daemon {
 public:
  explicit Daemon(DaemonArgs args) : args_(std::move(args)), log_(Logger("rigd")) {}

  int Run() {
    // 1. Config.
    auto cfg = LoadDaemonConfig(args_.config, args_.state_dir);
    if (!cfg.ok()) {
      std::cerr << "rigd: " << cfg.error().message << "\n";
      return 2;
    }
    // Subjects' photos and the database are personal data: nothing rigd writes is readable by other
    // users (files 0640, folders 0750; the control socket's mode is set on its own).
    umask(027);
    config_ = *cfg;
    live_ = std::make_shared<const DaemonConfig>(config_);
    if (Status st = MakeDirsDurable(config_.state_dir); !st.ok()) return Fail(st.error());
    if (config_.capture.realtime) LockMemory();
    // 2. Store and hardware.
    auto store = Store::Open(config_.storage.database);
    if (!store.ok()) return Fail(store.error().WithContext("database"));
    store_ = std::move(store).value();
    auto hw = BuildHardware(config_);
    if (!hw.ok()) return Fail(hw.error().WithContext("hardware"));
    hw_ = std::move(hw).value();
    std::string token;
    if (config_.control.tcp_enabled) {
      struct stat tst{};
      if (stat(config_.control.token_file.c_str(), &tst) == 0 && (tst.st_mode & 0077)) {
        return Fail(Error{ErrorCode::kPermissionDenied,
                          fmt::format("control.tcp.token_file {} is readable by other users (mode {:04o}); "
                                      "chmod 600 it",
                                      config_.control.token_file.string(), tst.st_mode & 07777)});
      }
      auto t = ReadFile(config_.control.token_file);
      if (!t.ok()) return Fail(t.error().WithContext("control.tcp.token_file"));
      token = *t;
      while (!token.empty() && (token.back() == '\n' || token.back() == ' ')) token.pop_back();
    }
    ControlServer::Options co;
    const ControlOptions& cc = config_.control;
    co.socket = cc.socket;
    co.socket_mode = cc.socket_mode;
    co.tcp_enabled = cc.tcp_enabled;
    co.tcp_port = cc.tcp_port;
    co.token = token;
    co.max_line_bytes = cc.max_line_bytes;
    co.max_connections = cc.max_connections;
    co.idle_timeout_s = cc.idle_timeout_s;
    co.max_queued_bytes = cc.max_queued_bytes;
    co.max_unauthenticated = cc.max_unauthenticated;
    co.handshake_timeout_s = cc.handshake_timeout_s;
    co.max_requests_per_s = cc.max_requests_per_s;
    co.read_threads = cc.read_threads;
    co.rig_threads = cc.rig_threads;
    co.event_history = static_cast<size_t>(cc.event_history);
    server_ = std::make_unique<ControlServer>(co, &registry_);
    EventSink sink = [this](const json& ev) { server_->Publish(ev); };
    downloader_ = std::make_unique<Downloader>(config_.download, config_.storage.reserve_mb, store_.get(),
                                               hw_->camera_ptrs(), hw_->free_space, sink);
    controller_ = std::make_unique<CaptureController>(config_, hw_.get(), store_.get(), downloader_.get(), sink);
    recovery_ = MakeRecoveryLadder(config_, hw_.get(), [this](const std::string& kind, const std::string& camera,
                                                              const std::string& msg) {
      store_->LogEvent(kind, camera, 0, msg);
      server_->Publish({{"event", kind}, {"camera", camera}, {"message", msg}});
    });
    downloader_->SetRecovery(recovery_.get());
    controller_->SetRecovery(recovery_.get());
    store_->LogEvent("start", "", 0, fmt::format("rigd started with {}", config_.source.string()));
    // 3. Resume.
    //    Resume() finds what the previous run left (images not final, photos that came after their download
    //    gave them up, captures whose status was never written) and does nothing when there is none.
    auto resumed = downloader_->Resume();
    if (!resumed.ok())
      log_->error("resume: {}", resumed.error().ToString());
    else if (!resumed->empty())
      log_->info("resume done: {} capture(s) updated", resumed->size());
    // 4. Signals, before the socket opens: a client that sees the socket may signal at once (systemd's
    //    reload, a test), and a SIGHUP before the handlers exist would end the process (default action).
    //    asio queues a signal that arrives before async_wait.
    boost::asio::io_context io;
    boost::asio::signal_set signals(io, SIGHUP, SIGTERM, SIGINT);
    // 5. Commands and socket.
    RegisterCommands();
    if (Status st = server_->Start(); !st.ok()) return Fail(st.error());
    std::function<void()> wait = [&] {
      signals.async_wait([&](const boost::system::error_code& ec, int sig) {
        if (ec) return;
        if (sig == SIGHUP) {
          (void)Reload("SIGHUP");
          wait();
        } else {
          log_->info("signal {}: finishing downloads in flight, then exiting", sig);
          downloader_->RequestStop();
          io.stop();
        }
      });
    };
    wait();
    log_->info("rigd ready: {} cameras ({} backend), trigger {}, feedback {}", hw_->cameras.size(),
               config_.backends.camera, hw_->trigger->name(), hw_->feedback->name());
    io.run();
    // 6. Shutdown.
    std::lock_guard lock(busy_);  // the command in flight finishes first
    server_->Stop();
    store_->LogEvent("stop", "", 0, "rigd stopped");
    log_->info("rigd stopped");
    return 0;
  }

 private:
  int Fail(const Error& e) {
    log_->critical("{}", e.ToString());
    return 1;
  }

  // What differs in `cfg` from the running config that a reload cannot apply in place.
  std::vector<std::string> NeedsRestart(const DaemonConfig& cfg) const {
    std::vector<std::string> out;
    const BackendOptions &a = cfg.backends, &b = config_.backends;
    if (a.camera != b.camera || a.trigger != b.trigger || a.feedback != b.feedback || a.stage != b.stage ||
        a.usb_control != b.usb_control || a.verify_serial != b.verify_serial) {
      out.push_back("backends");
    }
    for (const auto& [key, text] : cfg.section_json) {  // a plug-in's section (the sim's world is built from it)
      auto it = config_.section_json.find(key);
      if (it == config_.section_json.end() || it->second != text) out.push_back(key);
    }
    if (cfg.rig.cameras.size() != config_.rig.cameras.size()) out.push_back("rig_file");
    if (cfg.storage.root != config_.storage.root) out.push_back("storage");
    if (cfg.control.socket != config_.control.socket) out.push_back("control");
    return out;
  }

  // Kea's staged reload: the file is parsed and validated into a staging config; if that fails the
  // running config is kept and the reply says why (file, line and field); if it passes, thresholds and
  // timing apply in place (the operator's set-compensation and the last offsets survive), and what
  // needs a restart is named. `how`: "SIGHUP" or "config-reload".
  Response Reload(const char* how) {
    auto cfg = LoadDaemonConfig(config_.source, config_.state_dir);
    if (!cfg.ok()) {
      log_->error("{}: {} is invalid, keeping the running config:\n{}", how, config_.source.string(),
                  cfg.error().message);
      store_->LogEvent("reload_failed", "", 0, cfg.error().message);
      return Response{kResultError,
                      fmt::format("{} is invalid; the running config is kept: {}", config_.source.string(),
                                  cfg.error().message),
                      {{"file", config_.source.string()}}};
    }
    std::lock_guard lock(busy_);
    const std::vector<std::string> restart = NeedsRestart(*cfg);
    // The reloadable sections go into a new immutable snapshot, published in one step: a reader holds
    // either the old one or the new one, never a half-written config.
    auto next = std::make_shared<DaemonConfig>(*Live());
    next->capture = cfg->capture;
    next->preflight = cfg->preflight;
    {
      std::lock_guard cl(live_mu_);
      live_ = std::move(next);
    }
    // In place: connection threads keep using the same controller (it used to be replaced under their
    // feet), and the operator's set-compensation and the last exposure offsets survive.
    controller_->Reconfigure(cfg->capture, cfg->preflight);
    std::string text = fmt::format("config {} reloaded", config_.source.string());
    if (!restart.empty()) text += fmt::format(" (changes to {} need a restart)", fmt::join(restart, ", "));
    log_->info("{}: {}", how, text);
    store_->LogEvent("reload", "", 0, text);
    return Response::Ok(text, {{"file", config_.source.string()}, {"needs_restart", restart}});
  }

  // Rig operations run one at a time; a second one waits up to kRigWaitMs, then gets "busy".
  template <typename F>
  Response Exclusive(F&& f) {
    // Rig operations queue for a short while (a console's camera refresh ahead of a capture), but not
    // behind a capture or a protocol run.
    std::unique_lock lock(busy_, std::chrono::milliseconds(kRigWaitMs));
    if (!lock.owns_lock()) return Response::Error("busy: another rig operation is running");
    if (downloader_->stopping()) return Response::Error("rigd is shutting down");
    return f();
  }

  json CamerasJson() {
    json out = json::array();
    auto lags = controller_->CurrentLags();
    auto offs = controller_->LastOffsets();
    for (const auto& w : hw_->cameras) {
      CameraSnapshot s = w->Snapshot();
      json c = {{"position", s.spec.position}, {"serial", s.spec.serial}, {"model", s.spec.model},
                {"port", s.spec.usb_port},     {"bus", s.spec.usb_bus},   {"state", CameraStateName(s.state)},
                {"error", s.last_error}};
      c["battery_percent"] = s.status ? json(s.status->battery_percent) : json(nullptr);
      c["card_free_mb"] = s.status ? json(s.status->card_free_mb) : json(nullptr);
      c["lag_ms"] = lags.count(s.spec.position) ? json(lags[s.spec.position]) : json(nullptr);
      c["last_offset_ms"] = offs.count(s.spec.position) ? json(offs[s.spec.position]) : json(nullptr);
      out.push_back(c);
    }
    return out;
  }

  void RegisterCommands() {
    auto& r = registry_;
    r.Register("status", "daemon, session and image counts", [this](const json&) {
      json a = {{"rig", config_.rig.name}, {"cameras", hw_->cameras.size()}, {"camera_backend", config_.backends.camera},
                {"trigger", hw_->trigger->name()}, {"feedback", hw_->feedback->name()},
                {"compensate_lag", controller_->compensation()}};
      int ready = 0;
      for (const auto& w : hw_->cameras) ready += w->ready();
      a["cameras_ready"] = ready;
      for (ImageState s : {ImageState::kVerified, ImageState::kExpected, ImageState::kOnCamera, ImageState::kDownloaded,
                           ImageState::kMissing, ImageState::kCorrupt}) {
        a["images"][session::ImageStateName(s)] = store_->CountImages(s).value_or(-1);
      }
      auto sess = store_->OpenSession();
      if (sess.ok() && *sess) {
        a["session"] = {{"name", (*sess)->name}, {"subject", (*sess)->subject_code}, {"folder", (*sess)->folder}};
      }
      auto cal = store_->LatestCalibration();
      a["calibration_id"] = cal.ok() ? cal->first : 0;
      return Response::Ok(fmt::format("{}: {}/{} cameras ready", config_.rig.name, ready, hw_->cameras.size()), a);
    });
    r.Register("cameras", "per camera: serial, position, state, battery, card, lag, last offset", [this](const json& a) {
      ARG_OR_RESPOND(bool refresh, ArgBool(a, "refresh", true));
      if (refresh) {
        // One refresh at a time, shared by every caller within kCamerasMaxAgeNs of it: consoles polling
        // `cameras` cost the bodies one status query per body per interval, not one per call (each
        // refresh asks all 68 in parallel). A read never waits for the rig: while a rig operation runs,
        // the bodies' last known status.
        std::lock_guard rl(cameras_refresh_mu_);
        if (NowMono() - cameras_refreshed_ns_ >= kCamerasMaxAgeNs) {
          std::unique_lock lock(busy_, std::try_to_lock);
          if (!lock.owns_lock()) {
            return Response::Ok("cameras (last known status: a rig operation is running)",
                                {{"cameras", CamerasJson()}, {"cached", true}});
          }
          std::vector<std::thread> ts;
          for (auto& w : hw_->cameras) ts.emplace_back([&w] { (void)w->RefreshStatus(); });
          for (auto& t : ts) t.join();
          cameras_refreshed_ns_ = NowMono();
        }
        return Response::Ok("cameras", {{"cameras", CamerasJson()},
                                        {"age_ms", NsToMs(NowMono() - cameras_refreshed_ns_)}});
      }
      return Response::Ok("cameras", {{"cameras", CamerasJson()}});
    });
    r.Register("preflight", "checks every body, setting, battery, card and the disk before a subject", [this](const json&) {
      return Exclusive([&] {
        PreflightReport p = controller_->Preflight();
        store_->LogEvent("preflight", "", 0, p.ok ? "passed" : fmt::format("{} problem(s)", p.problems.size()));
        last_preflight_ok_ns_ = p.ok ? NowMono() : 0;
        return Response{p.ok ? kResultSuccess : kResultError,
                        p.ok ? "pre-flight passed: all cameras ready"
                             : fmt::format("pre-flight failed: {} problem(s)", p.problems.size()),
                        p.ToJson()};
      });
    }, CommandKind::kRig);
    r.Register("subject-add", "adds a subject: subject (pseudonymous id), consent, age, gender, occupation",
               [this](const json& a) {
                 SubjectInfo s;
                 ARG_OR_RESPOND(s.code, ArgString(a, "subject"));
                 ARG_OR_RESPOND(s.consent_scope, ArgString(a, "consent", std::string()));
                 ARG_OR_RESPOND(int64_t age, ArgInt(a, "age", -1, -1, 149));
                 if (age >= 0) s.age = static_cast<int>(age);
                 ARG_OR_RESPOND(s.gender, ArgString(a, "gender", std::string()));
                 ARG_OR_RESPOND(s.occupation, ArgString(a, "occupation", std::string()));
                 auto r2 = store_->AddSubject(s);
                 if (!r2.ok()) return FromError(r2.error());
                 store_->LogEvent("subject_add", "", 0, s.code);
                 return Response::Ok(fmt::format("subject {} added", s.code), {{"id", r2->id}, {"subject", s.code}});
               });
    r.Register("subject-list", "subjects (pseudonymous ids; personal fields only with include_personal)",
               [this](const json& a) {
                 ARG_OR_RESPOND(bool personal, ArgBool(a, "include_personal", false));
                 auto subs = store_->ListSubjects();
                 if (!subs.ok()) return FromError(subs.error());
                 json out = json::array();
                 for (const auto& s : *subs) {
                   json j = {{"subject", s.code}, {"consent", s.consent_scope}, {"created_at", s.created_at}};
                   if (personal) {
                     j["age"] = s.age ? json(*s.age) : json(nullptr);
                     j["gender"] = s.gender;
                     j["occupation"] = s.occupation;
                   }
                   out.push_back(j);
                 }
                 return Response{out.empty() ? kResultEmpty : kResultSuccess, fmt::format("{} subject(s)", out.size()),
                                 {{"subjects", out}}};
               });
    r.Register("session-start", "opens a session for a subject (after a passing preflight): subject, force", [this](const json& a) {
      ARG_OR_RESPOND(std::string subject, ArgString(a, "subject"));
      ARG_OR_RESPOND(bool force, ArgBool(a, "force", false));
      return Exclusive([&] {
        // The pre-flight gate: no subject sits down unless every body passed within the last 30 minutes.
        bool fresh = last_preflight_ok_ns_ && NowMono() - last_preflight_ok_ns_ < 30 * 60 * kNsPerS;
        if (!fresh && !force) {
          return Response::Error("pre-flight has not passed in the last 30 minutes: run rigctl preflight "
                                 "(or start with force, which is logged)");
        }
        if (!fresh) store_->LogEvent("session_forced", "", 0, "session started without a passing pre-flight");
        auto s = store_->StartSession(subject, config_.storage.root, FaceScapeProtocol());
        if (!s.ok()) return FromError(s.error());
        store_->LogEvent("session_start", "", 0, s->name);
        return Response::Ok(fmt::format("session {} started", s->name), {{"session", s->name}, {"folder", s->folder}});
      });
    }, CommandKind::kRig);
    r.Register("session-close", "closes the open session", [this](const json&) {
      return Exclusive([&] {
        auto s = store_->OpenSession();
        if (!s.ok()) return FromError(s.error());
        if (!*s) return Response{kResultEmpty, "no open session", json::object()};
        if (Status st = store_->CloseSession((*s)->id); !st.ok()) return FromError(st.error());
        store_->LogEvent("session_close", "", 0, (*s)->name);
        return Response::Ok(fmt::format("session {} closed", (*s)->name));
      });
    }, CommandKind::kRig);
    r.Register("session-status", "the open session's expressions and their takes", [this](const json&) {
      auto s = store_->OpenSession();
      if (!s.ok()) return FromError(s.error());
      if (!*s) return Response{kResultEmpty, "no open session", json::object()};
      auto ex = store_->Expressions((*s)->id);
      if (!ex.ok()) return FromError(ex.error());
      json list = json::array();
      int done = 0;
      for (const auto& e : *ex) {
        list.push_back({{"ordinal", e.ordinal}, {"expression", e.name}, {"status", e.status}, {"takes", e.takes}});
        done += e.status == session::ExpressionStatus::kDone;
      }
      return Response::Ok(fmt::format("session {}: {}/{} expressions done", (*s)->name, done, ex->size()),
                          {{"session", (*s)->name}, {"subject", (*s)->subject_code}, {"expressions", list}});
    });
    auto capture = [this](const json& a, bool retake) {
      ARG_OR_RESPOND(std::string expr, ArgString(a, "expression"));
      return Exclusive([&] {
        auto rep = controller_->Capture(expr, retake);
        if (!rep.ok()) return FromError(rep.error());
        std::string text = fmt::format("{} take {}: {} ({}/{} verified, spread {})", rep->expression, rep->take,
                                       session::CaptureStatusName(rep->status), rep->verified, rep->expected,
                                       rep->spread_ms < 0 ? std::string("unmeasured") : fmt::format("{:.2f} ms", rep->spread_ms));
        if (!rep->flash.is_null() && rep->shutter_spread_ms >= 0) {
          text += fmt::format(" [flash window: shutters {:.1f} ms apart, all open {:.1f} ms around the flash]",
                              rep->shutter_spread_ms, rep->flash.value("window_ms", -1.0));
        }
        if (rep->retake_recommended) text += fmt::format("; retake recommended: {}", fmt::join(rep->flags, ", "));
        return Response{rep->status == CaptureStatus::kFailed ? kResultError : kResultSuccess, text, rep->ToJson()};
      });
    };
    r.Register("capture", "captures an expression of the open session: expression", [capture](const json& a) { return capture(a, false); }, CommandKind::kRig);
    r.Register("retake", "another take of an expression: expression", [capture](const json& a) { return capture(a, true); }, CommandKind::kRig);
    r.Register("calibrate-lag", "fires test shots and stores each body's shutter lag: shots", [this](const json& a) {
      const int default_shots = Live()->capture.calibration_shots;
      ARG_OR_RESPOND(int64_t shots, ArgInt(a, "shots", default_shots, 1, 1000));
      return Exclusive([&] {
        auto rep = controller_->CalibrateLag(static_cast<int>(shots));
        if (!rep.ok()) return FromError(rep.error());
        return Response::Ok(fmt::format("calibration {}: {} bodies, max sd {:.3f} ms", rep->calibration_id,
                                        rep->lags.size(), rep->max_stddev_ms),
                            rep->ToJson());
      });
    }, CommandKind::kRig);
    r.Register("calibrate-rig", "photographs the calibration target for recon calibrate: first, placements",
               [this](const json& a) {
      ARG_OR_RESPOND(int64_t first, ArgInt(a, "first", 0, 0, 99));
      ARG_OR_RESPOND(int64_t count, ArgInt(a, "placements", 1, 1, 100));
      return Exclusive([&] {
        auto rep = controller_->CaptureTarget(static_cast<int>(first), static_cast<int>(count));
        if (!rep.ok()) return FromError(rep.error());
        int verified = 0, expected = 0;
        for (const auto& p : rep->placements) verified += p.verified, expected += p.expected;
        return Response{verified == expected ? kResultSuccess : kResultError,
                        fmt::format("calibration target: {} placement(s), {}/{} photos verified; next: recon calibrate",
                                    rep->placements.size(), verified, expected),
                        rep->ToJson()};
      });
    }, CommandKind::kRig);
    r.Register(
        "calibrate-intrinsics",
        "photographs the intrinsics board held before each body for recon calibrate-intrinsics: first, shots",
        [this](const json& a) {
          ARG_OR_RESPOND(int64_t first, ArgInt(a, "first", 0, 0, 99));
          ARG_OR_RESPOND(int64_t count, ArgInt(a, "shots", 8, 1, 100));
          return Exclusive([&] {
            auto rep = controller_->CaptureTarget(session::TargetKind::kBoard, static_cast<int>(first),
                                                  static_cast<int>(count));
            if (!rep.ok()) return FromError(rep.error());
            int verified = 0, expected = 0;
            for (const auto& p : rep->placements) verified += p.verified, expected += p.expected;
            return Response{
                verified == expected ? kResultSuccess : kResultError,
                fmt::format("intrinsics board: {} shot(s), {}/{} photos verified; next: recon calibrate-intrinsics",
                            rep->placements.size(), verified, expected),
                rep->ToJson()};
          });
        },
        CommandKind::kRig);
    r.Register("set-compensation", "lag compensation on or off: enabled", [this](const json& a) {
      ARG_OR_RESPOND(bool on, ArgBool(a, "enabled"));
      controller_->SetCompensation(on);
      store_->LogEvent("set_compensation", "", 0, on ? "on" : "off");
      return Response::Ok(fmt::format("lag compensation {}", on ? "on" : "off"));
    });
    r.Register("config-test", "validates the config file on disk without applying it", [this](const json&) {
      auto cfg = LoadDaemonConfig(config_.source, config_.state_dir);
      if (!cfg.ok()) {
        return Response{kResultError,
                        fmt::format("{} is invalid: {}", config_.source.string(), cfg.error().message),
                        {{"file", config_.source.string()}}};
      }
      const std::vector<std::string> restart = NeedsRestart(*cfg);
      return Response::Ok(
          restart.empty() ? fmt::format("{} is valid", config_.source.string())
                          : fmt::format("{} is valid; its changes to {} need a restart", config_.source.string(),
                                        fmt::join(restart, ", ")),
          {{"file", config_.source.string()}, {"needs_restart", restart}});
    });
    r.Register("config-reload", "reloads the config file (a bad file keeps the running config)",
               [this](const json&) { return Reload("config-reload"); }, CommandKind::kRig);
    r.Register("events", "the audit log, newest first: limit", [this](const json& a) {
      ARG_OR_RESPOND(int64_t limit, ArgInt(a, "limit", 50, 1, 10000));
      auto ev = store_->RecentEvents(static_cast<int>(limit));
      if (!ev.ok()) return FromError(ev.error());
      json out = json::array();
      for (const auto& e : *ev) {
        out.push_back({{"at", e.at}, {"kind", e.kind}, {"camera", e.camera}, {"capture", e.capture_id}, {"message", e.message}});
      }
      return Response::Ok(fmt::format("{} event(s)", out.size()), {{"events", out}});
    });
    r.Register("capture-info", "one capture and its images: capture", [this](const json& a) {
      ARG_OR_RESPOND(int64_t id, ArgInt(a, "capture", std::nullopt, 1, INT64_MAX));
      auto c = store_->GetCapture(id);
      if (!c.ok()) return FromError(c.error());
      auto imgs = store_->ImagesOf(id);
      json list = json::array();
      for (const auto& im : imgs.value_or({})) {
        list.push_back({{"camera", im.position}, {"state", im.state}, {"path", im.path}, {"sha256", im.sha256},
                        {"bytes", im.bytes}, {"error", im.error}});
      }
      return Response::Ok(fmt::format("capture {}: {}", c->trigger_id, session::CaptureStatusName(c->status)),
                          {{"trigger_id", c->trigger_id}, {"status", c->status}, {"spread_ms", c->spread_ms},
                           {"flags", c->flags}, {"timing_flags", c->timing_flags}, {"sync", c->sync},
                           {"shutter_spread_ms", c->shutter_spread_ms}, {"flash_window_ms", c->flash_window_ms},
                           {"flash_offset_ms", c->flash_ns ? NsToMs(c->flash_ns - c->t0_ns) : 0.0},
                           {"images", list}});
    });
    if (hw_->backend) {
      hw_->backend->RegisterCommands(
          r, [this](const std::string& kind, const std::string& camera, const std::string& msg) {
            store_->LogEvent(kind, camera, 0, msg);
          });
    }
  }

  DaemonArgs args_;
  std::shared_ptr<spdlog::logger> log_;
  DaemonConfig config_;
  std::unique_ptr<Store> store_;
  std::unique_ptr<Hardware> hw_;
  std::unique_ptr<Downloader> downloader_;
  std::unique_ptr<CaptureController> controller_;
  std::unique_ptr<RecoveryLadder> recovery_;
  CommandRegistry registry_;
  std::unique_ptr<ControlServer> server_;
  static constexpr int kRigWaitMs = 5000;  // how long a rig operation waits for the one in flight
  std::timed_mutex busy_;
  // `cameras`: the last status refresh of the bodies, shared by callers for kCamerasMaxAgeNs.
  static constexpr MonoNs kCamerasMaxAgeNs = 500 * kNsPerMs;
  std::mutex cameras_refresh_mu_;
  MonoNs cameras_refreshed_ns_ = 0;
  // The running config: an immutable snapshot that a reload replaces whole (Live()). config_ is the
  // config rigd started with and never changes; what differs from it in rig, backends, storage or
  // control needs a restart (NeedsRestart).
  mutable std::mutex live_mu_;
  std::shared_ptr<const DaemonConfig> live_;
  std::shared_ptr<const DaemonConfig> Live() const {
    std::lock_guard lock(live_mu_);
    return live_;
  }
  MonoNs last_preflight_ok_ns_ = 0;  // when pre-flight last passed (0 = never, or failed since)
};

}  // namespace

int RunDaemon(const DaemonArgs& args) {
  SetLogLevel(args.log_level);
  Daemon d(args);
  return d.Run();
}

}  // namespace facerig::rigd
