#include "rigd/config/daemon_config.h"

#include <fmt/format.h>

#include <mutex>

namespace facerig::rigd {
namespace fs = std::filesystem;

namespace {
std::mutex& ExtensionsMu() {
  static std::mutex mu;
  return mu;
}
std::vector<ConfigExtension>& Extensions() {
  static std::vector<ConfigExtension> v;
  return v;
}
}  // namespace

void RegisterConfigExtension(ConfigExtension e) {
  std::lock_guard lock(ExtensionsMu());
  auto& v = Extensions();
  for (auto& x : v) {
    if (x.backend == e.backend) {
      x = std::move(e);
      return;
    }
  }
  v.push_back(std::move(e));
}

std::vector<ConfigExtension> ConfigExtensions() {
  std::lock_guard lock(ExtensionsMu());
  return Extensions();
}

const std::vector<std::string>& SyncModeNames() {
  static const std::vector<std::string> names = {"shutter", "flash_window"};
  return names;
}

Result<DaemonConfig> LoadDaemonConfig(const fs::path& file, const fs::path& state_dir) {
  FR_ASSIGN_OR_RETURN(ConfigReader r, ConfigReader::Load(file));
  DaemonConfig c;
  c.source = fs::absolute(file);
  c.state_dir = fs::absolute(state_dir);
  auto root = r.Root();
  const std::vector<ConfigExtension> plugins = ConfigExtensions();
  {
    std::vector<std::string_view> keys = {"rig_file", "backends",  "capture", "download",
                                          "storage",  "preflight", "control", "usb_recovery"};
    for (const auto& e : plugins) keys.push_back(e.backend);
    r.KnownKeys(root, keys);
  }
  // Built-in names, then the plug-ins' for each field.
  auto names = [&plugins](std::vector<std::string> builtin, bool ConfigExtension::*offers) {
    for (const auto& e : plugins) {
      if (e.*offers) builtin.push_back(e.backend);
    }
    return builtin;
  };
  auto plugin = [&plugins](const std::string& name) -> const ConfigExtension* {
    for (const auto& e : plugins) {
      if (e.backend == name) return &e;
    }
    return nullptr;
  };
  if (auto b = r.Object(root, "backends", false)) {
    r.KnownKeys(*b, {"camera", "trigger", "feedback", "stage", "verify_serial", "usb_control"});
    c.backends.camera = r.Enum(*b, "camera", names({"gphoto2"}, &ConfigExtension::camera), c.backends.camera);
    c.backends.trigger = r.Enum(*b, "trigger", names({"gpio", "usb"}, &ConfigExtension::trigger), c.backends.trigger);
    c.backends.feedback =
        r.Enum(*b, "feedback", names({"gpio", "none"}, &ConfigExtension::feedback), c.backends.feedback);
    c.backends.stage = r.Enum(*b, "stage", names({"none"}, &ConfigExtension::stage), c.backends.stage);
    c.backends.verify_serial = r.Bool(*b, "verify_serial", true);
    if (b->json->contains("usb_control")) {
      c.backends.usb_control = r.Enum(*b, "usb_control", names({"libusb", "none"}, &ConfigExtension::usb_control));
    }
    // A plug-in's parts share its world: each one named needs the plug-in's cameras.
    const std::pair<const char*, const std::string*> parts[] = {{"trigger", &c.backends.trigger},
                                                                {"feedback", &c.backends.feedback},
                                                                {"stage", &c.backends.stage},
                                                                {"usb_control", &c.backends.usb_control}};
    for (const auto& [field, value] : parts) {
      if (plugin(*value) && c.backends.camera != *value) {
        r.Fail(
            *b, field,
            fmt::format("{} {} needs the {} camera backend (backends.camera \"{}\")", field, *value, *value, *value));
      }
    }
    if (c.backends.trigger == "gpio" && plugin(c.backends.camera)) {
      r.Fail(*b, "trigger",
             fmt::format("the gpio trigger needs real cameras, not {} (use trigger \"{}\" or \"usb\")",
                         c.backends.camera, c.backends.camera));
    }
    if (plugin(c.backends.camera) && c.backends.trigger != c.backends.camera && c.backends.trigger != "usb") {
      r.Fail(*b, "trigger",
             fmt::format("{} cameras are fired by trigger \"{}\" or \"usb\"", c.backends.camera, c.backends.camera));
    }
  }
  const ConfigExtension* trigger_plugin = plugin(c.backends.trigger);
  const bool needs_gpio = c.backends.trigger == "gpio" || c.backends.feedback == "gpio" ||
                          (trigger_plugin && trigger_plugin->trigger_uses_lines);

  // The rig file: its own document, validated with its own line numbers.
  std::string rig_file = r.String(root, "rig_file", std::string("rig.json"));
  if (!r.has_errors()) {
    fs::path rig_path = ResolveConfigPath(r.base_dir(), rig_file);
    auto rr = ConfigReader::Load(rig_path);
    if (!rr.ok()) return rr.error().WithContext(fmt::format("{}: rig_file", file.filename().string()));
    c.rig = ReadRigSpec(*rr, needs_gpio);
    FR_RETURN_IF_ERROR(rr->Finish());
  }

  if (auto n = r.Object(root, "capture", false)) {
    r.KnownKeys(*n, {"spread_limit_ms", "max_release_late_ms", "lead_ms", "pulse_ms", "feedback_timeout_ms",
                     "file_timeout_ms", "compensate_lag", "realtime", "max_retakes", "calibration_shots", "sync",
                     "flash_shutter", "flash_duration_ms", "flash_min_margin_sd", "drive_mode", "drive_mode_settings",
                     "mirror_settle_ms", "lag_tracking_weight"});
    auto& o = c.capture;
    o.spread_limit_ms = r.Number(*n, "spread_limit_ms", o.spread_limit_ms, 0.01, 1000);
    o.max_release_late_ms = r.Number(*n, "max_release_late_ms", o.max_release_late_ms, 0.01, 1000);
    o.lead_ms = r.Number(*n, "lead_ms", o.lead_ms, 1, 10000);
    o.pulse_ms = r.Number(*n, "pulse_ms", o.pulse_ms, 1, 1000);
    o.feedback_timeout_ms = r.Number(*n, "feedback_timeout_ms", o.feedback_timeout_ms, 1, 60000);
    o.file_timeout_ms = r.Number(*n, "file_timeout_ms", o.file_timeout_ms, 10, 600000);
    o.compensate_lag = r.Bool(*n, "compensate_lag", o.compensate_lag);
    o.realtime = r.Bool(*n, "realtime", o.realtime);
    o.max_retakes = static_cast<int>(r.Integer(*n, "max_retakes", o.max_retakes, 0, 100));
    o.calibration_shots = static_cast<int>(r.Integer(*n, "calibration_shots", o.calibration_shots, 1, 1000));
    std::string sync = r.Enum(*n, "sync", SyncModeNames(), SyncModeNames()[static_cast<size_t>(o.sync)]);
    o.sync = sync == "flash_window" ? SyncMode::kFlashWindow : SyncMode::kShutter;
    o.flash_shutter = r.String(*n, "flash_shutter", o.flash_shutter);
    if (!ShutterSpeedSeconds(o.flash_shutter)) {
      r.Fail(*n, "flash_shutter", fmt::format("'{}' is not a shutter speed (e.g. \"1/10\" or \"0.25\")", o.flash_shutter));
    }
    o.flash_duration_ms = r.Number(*n, "flash_duration_ms", o.flash_duration_ms, 0.01, 100);
    o.flash_min_margin_sd = r.Number(*n, "flash_min_margin_sd", o.flash_min_margin_sd, 0, 100);
    std::string mode = r.Enum(*n, "drive_mode", DriveModeNames(), DriveModeName(o.drive_mode));
    if (auto m = ParseDriveMode(mode); m.ok()) o.drive_mode = *m;
    if (auto dm = r.Object(*n, "drive_mode_settings", false)) {
      for (const auto& [name, kv] : dm->json->items()) {
        if (!ParseDriveMode(name).ok()) {
          r.Fail(*dm, name, fmt::format("not a drive mode (one of {})", fmt::join(DriveModeNames(), ", ")));
          continue;
        }
        if (!kv.is_object()) {
          r.Fail(*dm, name, "must be an object of libgphoto2 config names and values");
          continue;
        }
        auto& out = o.drive_mode_settings[name];
        out.clear();
        for (const auto& [key, value] : kv.items()) {
          if (!value.is_string()) r.Fail(ConfigReader::Node{&kv, dm->path + "/" + name}, key, "must be a string");
          else out[key] = value.get<std::string>();
        }
      }
    }
    o.mirror_settle_ms = r.Number(*n, "mirror_settle_ms", o.mirror_settle_ms, 0, 5000);
    o.lag_tracking_weight = r.Number(*n, "lag_tracking_weight", o.lag_tracking_weight, 0, 1);
    if (o.sync == SyncMode::kFlashWindow && !r.has_errors()) {
      if (c.backends.trigger == "usb") {
        r.Fail(*n, "sync",
               "flash_window needs a line trigger with a strobe output (backends.trigger gpio, or a plug-in's)");
      } else if (!c.rig.strobe) {
        r.Fail(*n, "sync", fmt::format("flash_window needs the rig's strobe line: add \"strobe\": {{\"chip\": ..., "
                                       "\"offset\": ...}} to {}", rig_file));
      }
    }
  }
  if (auto n = r.Object(root, "download", false)) {
    r.KnownKeys(*n, {"per_bus", "retries", "delete_after_verify", "min_mb_per_s", "late_photo_s"});
    c.download.late_photo_s = r.Number(*n, "late_photo_s", c.download.late_photo_s, 0, 3600);
    c.download.min_mb_per_s = r.Number(*n, "min_mb_per_s", c.download.min_mb_per_s, 0);
    c.download.per_bus = static_cast<int>(r.Integer(*n, "per_bus", c.download.per_bus, 1, 64));
    c.download.retries = static_cast<int>(r.Integer(*n, "retries", c.download.retries, 0, 20));
    c.download.delete_after_verify = r.Bool(*n, "delete_after_verify", c.download.delete_after_verify);
  }
  if (auto n = r.Object(root, "storage", false)) {
    r.KnownKeys(*n, {"root", "database", "reserve_mb"});
    c.storage.root = ResolveConfigPath(c.state_dir, r.String(*n, "root", std::string("sessions")));
    c.storage.database = ResolveConfigPath(c.state_dir, r.String(*n, "database", std::string("rigd.sqlite")));
    c.storage.reserve_mb = r.Number(*n, "reserve_mb", c.storage.reserve_mb, 0);
  } else {
    c.storage.root = c.state_dir / "sessions";
    c.storage.database = c.state_dir / "rigd.sqlite";
  }
  if (auto n = r.Object(root, "preflight", false)) {
    r.KnownKeys(*n, {"min_battery_percent", "min_card_free_mb", "settings", "session_expressions", "min_usb_balance"});
    auto& p = c.preflight;
    p.min_battery_percent = r.Number(*n, "min_battery_percent", p.min_battery_percent, 0, 100);
    p.min_card_free_mb = r.Number(*n, "min_card_free_mb", p.min_card_free_mb, 0);
    p.session_expressions = static_cast<int>(r.Integer(*n, "session_expressions", p.session_expressions, 1, 1000));
    p.min_usb_balance = r.Number(*n, "min_usb_balance", p.min_usb_balance, 0, 1);
    if (n->json->contains("settings")) {
      p.settings.clear();
      for (const auto& s : r.Array(*n, "settings")) {
        if (!s.json->is_string()) r.Fail(s, "", "must be a setting name");
        else p.settings.push_back(s.json->get<std::string>());
      }
    }
  }
  c.control.socket = c.state_dir / "rigd.sock";
  if (auto n = r.Object(root, "control", false)) {
    r.KnownKeys(*n, {"socket", "socket_mode", "tcp", "max_line_bytes", "max_connections", "idle_timeout_s",
                     "max_queued_mb", "max_requests_per_s", "read_threads", "rig_threads", "event_history"});
    c.control.socket = ResolveConfigPath(c.state_dir, r.String(*n, "socket", std::string("rigd.sock")));
    std::string mode = r.String(*n, "socket_mode", std::string("0660"));
    try {
      c.control.socket_mode = std::stoi(mode, nullptr, 8);
    } catch (...) {
      r.Fail(*n, "socket_mode", "must be an octal mode such as \"0660\"");
    }
    if (c.control.socket_mode & 0007) r.Fail(*n, "socket_mode", "must not give access to others (o=---)");
    c.control.max_line_bytes = static_cast<size_t>(r.Integer(*n, "max_line_bytes", 65536, 256, 16 << 20));
    c.control.max_connections = static_cast<int>(r.Integer(*n, "max_connections", c.control.max_connections, 1, 1024));
    c.control.idle_timeout_s = r.Number(*n, "idle_timeout_s", c.control.idle_timeout_s, 1, 86400);
    c.control.max_queued_bytes =
        static_cast<size_t>(r.Number(*n, "max_queued_mb", static_cast<double>(c.control.max_queued_bytes) / 1e6, 0.01, 1024) * 1e6);
    c.control.max_requests_per_s = r.Number(*n, "max_requests_per_s", c.control.max_requests_per_s, 0, 1e6);
    c.control.read_threads = static_cast<int>(r.Integer(*n, "read_threads", c.control.read_threads, 1, 64));
    c.control.rig_threads = static_cast<int>(r.Integer(*n, "rig_threads", c.control.rig_threads, 1, 16));
    c.control.event_history = static_cast<int>(r.Integer(*n, "event_history", c.control.event_history, 0, 10'000'000));
    if (auto t = r.Object(*n, "tcp", false)) {
      r.KnownKeys(*t, {"enabled", "port", "token_file", "max_unauthenticated", "handshake_timeout_s"});
      c.control.max_unauthenticated =
          static_cast<int>(r.Integer(*t, "max_unauthenticated", c.control.max_unauthenticated, 1, 1024));
      c.control.handshake_timeout_s = r.Number(*t, "handshake_timeout_s", c.control.handshake_timeout_s, 0.1, 600);
      c.control.tcp_enabled = r.Bool(*t, "enabled", false);
      c.control.tcp_port = static_cast<int>(r.Integer(*t, "port", 7470, 1, 65535));
      std::string tok = r.String(*t, "token_file", std::string());
      if (c.control.tcp_enabled && tok.empty()) r.Fail(*t, "token_file", "TCP control needs a token file");
      if (!tok.empty()) c.control.token_file = ResolveConfigPath(c.state_dir, tok);
    }
  }
  if (c.backends.usb_control.empty()) {
    const ConfigExtension* cam = plugin(c.backends.camera);
    c.backends.usb_control = cam ? (cam->usb_control ? cam->backend : "none") : "libusb";
  }
  if (auto n = r.Object(root, "usb_recovery", false)) {
    r.KnownKeys(*n, {"enabled", "power_off_ms", "reenumerate_s", "settle_ms"});
    auto& u = c.usb_recovery;
    u.enabled = r.Bool(*n, "enabled", u.enabled);
    u.power_off_ms = r.Number(*n, "power_off_ms", u.power_off_ms, 0, 60000);
    u.reenumerate_s = r.Number(*n, "reenumerate_s", u.reenumerate_s, 0.1, 600);
    u.settle_ms = r.Number(*n, "settle_ms", u.settle_ms, 0, 60000);
  }
  for (const auto& e : plugins) {
    auto n = r.Object(root, e.backend, false);
    c.sections[e.backend] = e.parse(r, n ? &*n : nullptr, r.base_dir());
    c.section_json[e.backend] = n ? n->json->dump() : std::string();
  }
  FR_RETURN_IF_ERROR(r.Finish());
  return c;
}

}  // namespace facerig::rigd
