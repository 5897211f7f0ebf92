#include "hw_sim/rig/sim_options.h"

#include <algorithm>

#include <fmt/format.h>

namespace facerig::sim {

const std::vector<std::string>& FaultKindNames() {
  static const std::vector<std::string> names = {"disconnect", "hang",           "corrupt_file", "missed_trigger",
                                                 "card_full",  "host_disk_full", "slow_bus",     "wrong_serial",
                                                 "lag_shift",  "slow_card"};
  return names;
}

Result<FaultKind> ParseFaultKind(const std::string& name) {
  const auto& names = FaultKindNames();
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return static_cast<FaultKind>(i);
  }
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("unknown fault kind '{}' (one of {})", name, fmt::join(names, ", ")));
}

std::string FaultKindName(FaultKind kind) { return FaultKindNames()[static_cast<size_t>(kind)]; }

Status SimOptions::Check() const {
  if (!(image_scale > 0 && image_scale <= 1)) return MakeError(ErrorCode::kInvalidArgument, "image_scale must be in (0, 1]");
  if (bus_mb_per_s <= 0) return MakeError(ErrorCode::kInvalidArgument, "bus_mb_per_s must be positive");
  if (unit_lag_spread_ms < 0) return MakeError(ErrorCode::kInvalidArgument, "unit_lag_spread_ms is negative");
  if (flash_duration_ms <= 0) return MakeError(ErrorCode::kInvalidArgument, "flash_duration_ms must be positive");
  if (!(ambient_light >= 0 && ambient_light <= 1)) return MakeError(ErrorCode::kInvalidArgument, "ambient_light must be in [0, 1]");
  return OkStatus();
}

ShutterTiming SimOptions::TimingOf(const std::string& model, double nominal_lag_ms, DriveMode mode) const {
  ShutterTiming t = DefaultShutterTiming(model, nominal_lag_ms).at(mode);
  if (auto it = timing.find(model); it != timing.end()) {
    if (auto m = it->second.find(mode); m != it->second.end()) t = m->second;
  }
  if (jitter_ms >= 0) t.jitter_ms = jitter_ms;
  return t;
}

Fault ReadFault(ConfigReader& r, const ConfigReader::Node& n) {
  r.KnownKeys(n, {"kind", "camera", "count", "factor", "cure", "shift_ms", "delay_ms"});
  Fault f;
  std::string kind = r.Enum(n, "kind", FaultKindNames());
  if (auto k = ParseFaultKind(kind); k.ok()) f.kind = *k;
  f.camera = r.String(n, "camera", std::string());
  if (f.kind != FaultKind::kHostDiskFull && f.camera.empty()) r.Fail(n, "camera", "this fault needs a camera");
  f.count = static_cast<int>(r.Integer(n, "count", 1, 1, 1000000));
  f.factor = r.Number(n, "factor", 0.05, 1e-4, 1);
  f.shift_ms = r.Number(n, "shift_ms", 0, -200, 200);
  f.delay_ms = r.Number(n, "delay_ms", 0, 0, 600000);
  std::string cure = r.Enum(n, "cure", {"none", "reset", "power_cycle"}, "none");
  f.cure = cure == "reset" ? Cure::kReset : cure == "power_cycle" ? Cure::kPowerCycle : Cure::kNone;
  return f;
}

SimOptions ReadSimOptions(ConfigReader& r, const ConfigReader::Node& n) {
  r.KnownKeys(n, {"seed", "image_scale", "unit_lag_spread_ms", "jitter_ms", "sleep_after_s", "sleep_extra_ms",
                  "bus_mb_per_s", "write_ms", "card_mb", "battery_percent", "usb_timeout_ms", "motion_mm_per_s",
                  "card_dir", "faults", "usb_release_min_ms", "usb_release_max_ms", "images", "mesh_levels", "supersample", "truth_texture", "ict_dir",
                  "expressions_file", "timing", "flash_duration_ms", "ambient_light", "moved_cameras", "photometry"});
  SimOptions o;
  o.seed = static_cast<uint64_t>(r.Integer(n, "seed", 1, 0));
  o.image_scale = r.Number(n, "image_scale", o.image_scale, 1e-3, 1);
  o.unit_lag_spread_ms = r.Number(n, "unit_lag_spread_ms", o.unit_lag_spread_ms, 0, 50);
  o.jitter_ms = r.Number(n, "jitter_ms", o.jitter_ms, -1, 50);
  o.flash_duration_ms = r.Number(n, "flash_duration_ms", o.flash_duration_ms, 0.01, 50);
  o.ambient_light = r.Number(n, "ambient_light", o.ambient_light, 0, 1);
  if (n.json->contains("photometry") && (*n.json)["photometry"].is_string()) {
    if (r.Enum(n, "photometry", {"identical"}, "identical") == "identical") o.photometry = PhotometryOptions::Identical();
  } else if (auto p = r.Object(n, "photometry", false)) {
    PhotometryOptions& ph = o.photometry;
    r.KnownKeys(*p, {"model_ev_min", "model_ev_max", "body_ev_sd", "flicker_ev_sd", "model_wb_sd", "body_wb_sd",
                     "flash_ev_sd"});
    ph.model_ev_min = r.Number(*p, "model_ev_min", ph.model_ev_min, -3, 3);
    ph.model_ev_max = r.Number(*p, "model_ev_max", ph.model_ev_max, ph.model_ev_min, 3);
    ph.body_ev_sd = r.Number(*p, "body_ev_sd", ph.body_ev_sd, 0, 1);
    ph.flicker_ev_sd = r.Number(*p, "flicker_ev_sd", ph.flicker_ev_sd, 0, 1);
    ph.model_wb_sd = r.Number(*p, "model_wb_sd", ph.model_wb_sd, 0, 0.3);
    ph.body_wb_sd = r.Number(*p, "body_wb_sd", ph.body_wb_sd, 0, 0.3);
    ph.flash_ev_sd = r.Number(*p, "flash_ev_sd", ph.flash_ev_sd, 0, 1);
  }
  if (auto t = r.Object(n, "timing", false)) {
    for (const auto& [model, modes] : t->json->items()) {
      ConfigReader::Node mn{&modes, t->path + "/" + model};
      if (!modes.is_object()) {
        r.Fail(*t, model, "must be an object of drive modes");
        continue;
      }
      for (const auto& [mode, v] : modes.items()) {
        auto dm = ParseDriveMode(mode);
        if (!dm.ok()) {
          r.Fail(mn, mode, dm.error().message);
          continue;
        }
        ConfigReader::Node vn{&v, mn.path + "/" + mode};
        r.KnownKeys(vn, {"lag_ms", "jitter_ms"});
        o.timing[model][*dm] = {r.Number(vn, "lag_ms", std::nullopt, 1, 1000), r.Number(vn, "jitter_ms", std::nullopt, 0, 100)};
      }
    }
  }
  o.sleep_after_s = r.Number(n, "sleep_after_s", o.sleep_after_s, 0);
  o.sleep_extra_ms = r.Number(n, "sleep_extra_ms", o.sleep_extra_ms, 0, 5000);
  o.bus_mb_per_s = r.Number(n, "bus_mb_per_s", o.bus_mb_per_s, 0.01, 10000);
  o.write_ms = r.Number(n, "write_ms", o.write_ms, 0, 60000);
  o.card_mb = r.Number(n, "card_mb", o.card_mb, 0);
  o.battery_percent = r.Number(n, "battery_percent", o.battery_percent, 0, 100);
  o.usb_timeout_ms = r.Number(n, "usb_timeout_ms", o.usb_timeout_ms, 1, 600000);
  o.usb_release_min_ms = r.Number(n, "usb_release_min_ms", o.usb_release_min_ms, 0, 1000);
  o.usb_release_max_ms = r.Number(n, "usb_release_max_ms", o.usb_release_max_ms, o.usb_release_min_ms, 1000);
  o.motion_mm_per_s = r.Number(n, "motion_mm_per_s", o.motion_mm_per_s, 0, 1000);
  o.card_dir = r.String(n, "card_dir", o.card_dir);
  o.images = r.Enum(n, "images", {"render", "pattern"}, o.images);
  o.mesh_levels = static_cast<int>(r.Integer(n, "mesh_levels", o.mesh_levels, 0, 5));
  o.supersample = static_cast<int>(r.Integer(n, "supersample", o.supersample, 1, 8));
  o.truth_texture = static_cast<int>(r.Integer(n, "truth_texture", o.truth_texture, 16, 8192));
  o.ict_dir = r.String(n, "ict_dir", o.ict_dir);
  o.expressions_file = r.String(n, "expressions_file", o.expressions_file);
  for (const auto& f : r.Array(n, "faults", false)) o.faults.push_back(ReadFault(r, f));
  if (auto m = r.Object(n, "moved_cameras", false)) {
    for (const auto& [pos, v] : m->json->items()) {
      ConfigReader::Node vn{&v, m->path + "/" + pos};
      if (!v.is_object()) {
        r.Fail(*m, pos, "must be an object with shift_mm and/or rotate_deg");
        continue;
      }
      r.KnownKeys(vn, {"shift_mm", "rotate_deg"});
      MovedCamera mc;
      for (const char* key : {"shift_mm", "rotate_deg"}) {
        auto it = v.find(key);
        if (it == v.end()) continue;
        if (!it->is_array() || it->size() != 3 ||
            !std::all_of(it->begin(), it->end(), [](const nlohmann::json& x) { return x.is_number(); })) {
          r.Fail(vn, key, "must be an array of 3 numbers");
          continue;
        }
        double* out = std::string(key) == "shift_mm" ? mc.shift_mm : mc.rotate_deg;
        for (int k = 0; k < 3; ++k) out[k] = (*it)[k].get<double>();
      }
      o.moved_cameras[pos] = mc;
    }
  }
  return o;
}

}  // namespace facerig::sim
