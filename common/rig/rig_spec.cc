#include "common/rig/rig_spec.h"

#include <fmt/format.h>

#include <algorithm>
#include <set>

namespace facerig {

const CameraSpec* RigSpec::Find(const std::string& key) const {
  for (const auto& c : cameras) {
    if (c.serial == key || c.position == key) return &c;
  }
  return nullptr;
}

const std::vector<std::string>& DriveModeNames() {
  static const std::vector<std::string> names = {"viewfinder", "mirror_lockup", "live_view"};
  return names;
}

Result<DriveMode> ParseDriveMode(const std::string& name) {
  const auto& names = DriveModeNames();
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return static_cast<DriveMode>(i);
  }
  return MakeError(ErrorCode::kInvalidArgument,
                   fmt::format("unknown drive mode '{}' (one of {})", name, fmt::join(names, ", ")));
}

std::string DriveModeName(DriveMode mode) { return DriveModeNames()[static_cast<size_t>(mode)]; }

std::optional<int> UsbBusOfPort(const std::string& port) {
  int bus = 0, dev = 0;
  if (std::sscanf(port.c_str(), "usb:%d,%d", &bus, &dev) == 2 && bus > 0) return bus;
  return std::nullopt;
}

std::vector<UsbBusLoad> UsbBusLoads(const RigSpec& rig) {
  std::map<int, UsbBusLoad> by_bus;
  for (const CameraSpec& c : rig.cameras) {
    UsbBusLoad& l = by_bus[c.usb_bus];
    l.bus = c.usb_bus;
    ++l.cameras;
    auto m = rig.models.find(c.model);
    if (m != rig.models.end()) l.mb += m->second.jpeg_mb;
  }
  std::vector<UsbBusLoad> out;
  for (const auto& [bus, l] : by_bus) out.push_back(l);
  return out;
}

double UsbBalance(const std::vector<UsbBusLoad>& loads) {
  double sum = 0, busiest = 0;
  for (const UsbBusLoad& l : loads) {
    sum += l.mb;
    busiest = std::max(busiest, l.mb);
  }
  return busiest > 0 ? sum / static_cast<double>(loads.size()) / busiest : 1.0;
}

namespace {

std::optional<GpioLine> ReadLine(ConfigReader& r, const ConfigReader::Node& cam, const char* key) {
  auto n = r.Object(cam, key, /*required=*/false);
  if (!n) return std::nullopt;
  r.KnownKeys(*n, {"chip", "offset"});
  GpioLine l;
  l.chip = r.String(*n, "chip");
  l.offset = static_cast<int>(r.Integer(*n, "offset", {}, 0, 4095));
  return l;
}

// A member that is an array of 3 numbers.
bool ReadVec3(ConfigReader& r, const ConfigReader::Node& obj, std::string_view key, double out[3]) {
  auto it = obj.json->find(std::string(key));
  if (it == obj.json->end() || !it->is_array() || it->size() != 3 ||
      !std::all_of(it->begin(), it->end(), [](const nlohmann::json& v) { return v.is_number(); })) {
    r.Fail(obj, key, "must be an array of 3 numbers (mm)");
    return false;
  }
  for (int k = 0; k < 3; ++k) out[k] = (*it)[k].get<double>();
  return true;
}

}  // namespace

RigSpec ReadRigSpec(ConfigReader& r, bool require_gpio) {
  RigSpec spec;
  auto root = r.Root();
  spec.name = r.String(root, "name", "rig");

  if (auto models = r.Object(root, "models")) {
    for (auto it = models->json->begin(); it != models->json->end(); ++it) {
      ConfigReader::Node m{&*it, models->path + "/" + EscapePointerToken(it.key())};
      r.KnownKeys(m, {"width_px", "height_px", "jpeg_mb", "nominal_lag_ms", "lens_mm", "sensor_width_mm"});
      CameraModel cm;
      cm.name = it.key();
      cm.width_px = static_cast<int>(r.Integer(m, "width_px", {}, 16, 20000));
      cm.height_px = static_cast<int>(r.Integer(m, "height_px", {}, 16, 20000));
      cm.jpeg_mb = r.Number(m, "jpeg_mb", {}, 0.01, 500);
      cm.nominal_lag_ms = r.Number(m, "nominal_lag_ms", {}, 0, 2000);
      cm.lens_mm = r.Number(m, "lens_mm", 0.0, 0, 2000);
      cm.sensor_width_mm = r.Number(m, "sensor_width_mm", 0.0, 0, 200);
      spec.models[cm.name] = cm;
    }
  }

  std::map<std::string, int> chip_lines;
  if (auto gpio = r.Object(root, "gpio", /*required=*/false)) {
    r.KnownKeys(*gpio, {"chips"});
    for (auto& c : r.Array(*gpio, "chips")) {
      r.KnownKeys(c, {"name", "lines"});
      GpioChip chip{r.String(c, "name"), static_cast<int>(r.Integer(c, "lines", {}, 1, 4096))};
      if (!chip_lines.emplace(chip.name, chip.num_lines).second) r.Fail(c, "name", "chip declared twice");
      spec.chips.push_back(chip);
    }
  }

  std::set<std::string> serials, positions, ports;
  std::map<GpioLine, std::string> line_users;
  auto check_line = [&](const ConfigReader::Node& cam, const char* role, const std::optional<GpioLine>& l,
                        const std::string& who) {
    if (!l) return;
    auto it = chip_lines.find(l->chip);
    if (it == chip_lines.end()) {
      r.Fail(cam, role, fmt::format("chip '{}' is not declared in /gpio/chips", l->chip));
      return;
    }
    if (l->offset >= it->second) {
      r.Fail(cam, role, fmt::format("offset {} does not exist on {} ({} lines)", l->offset, l->chip,
                                    it->second));
    }
    auto [pos, fresh] = line_users.emplace(*l, who + " " + role);
    if (!fresh) {
      r.Fail(cam, role, fmt::format("{} line {} is already wired to {}", l->chip, l->offset, pos->second));
    }
  };

  auto cams = r.Array(root, "cameras");
  if (cams.empty()) r.Fail(root, "cameras", "the rig needs at least one camera");
  for (auto& c : cams) {
    r.KnownKeys(c, {"serial", "model", "position", "usb_port", "usb_bus", "focus", "release", "feedback", "nominal"});
    CameraSpec cs;
    cs.index = static_cast<int>(spec.cameras.size());
    cs.serial = r.String(c, "serial");
    cs.model = r.String(c, "model");
    cs.position = r.String(c, "position");
    cs.usb_port = r.String(c, "usb_port", "");
    if (cs.serial.empty()) r.Fail(c, "serial", "must not be empty");
    if (!serials.insert(cs.serial).second) r.Fail(c, "serial", "duplicate serial number " + cs.serial);
    if (!positions.insert(cs.position).second) r.Fail(c, "position", "duplicate position " + cs.position);
    if (!cs.usb_port.empty() && !ports.insert(cs.usb_port).second) {
      r.Fail(c, "usb_port", "two cameras on one port " + cs.usb_port);
    }
    if (!spec.models.count(cs.model)) r.Fail(c, "model", "unknown model '" + cs.model + "'");
    auto bus = UsbBusOfPort(cs.usb_port);
    cs.usb_bus = static_cast<int>(r.Integer(c, "usb_bus", bus.value_or(0), 0, 255));
    cs.focus = ReadLine(r, c, "focus");
    cs.release = ReadLine(r, c, "release");
    cs.feedback = ReadLine(r, c, "feedback");
    if (auto nom = r.Object(c, "nominal", /*required=*/false)) {
      r.KnownKeys(*nom, {"center_mm", "aim_mm"});
      NominalPose p;
      bool ok = ReadVec3(r, *nom, "center_mm", p.center_mm) && ReadVec3(r, *nom, "aim_mm", p.aim_mm);
      double d2 = 0;
      for (int k = 0; k < 3; ++k) d2 += (p.aim_mm[k] - p.center_mm[k]) * (p.aim_mm[k] - p.center_mm[k]);
      if (ok && d2 < 1) r.Fail(*nom, "aim_mm", "must differ from center_mm");
      if (ok) cs.nominal = p;
    }
    if (require_gpio && !cs.release) r.Fail(c, "release", "a gpio trigger needs a release line per camera");
    std::string who = cs.position.empty() ? cs.serial : cs.position;
    check_line(c, "focus", cs.focus, who);
    check_line(c, "release", cs.release, who);
    check_line(c, "feedback", cs.feedback, who);
    spec.cameras.push_back(cs);
  }
  spec.strobe = ReadLine(r, root, "strobe");
  if (auto t = r.Object(root, "calibration_target", /*required=*/false)) {
    r.KnownKeys(*t, {"shape", "radius_mm"});
    spec.calibration_target.shape = r.Enum(*t, "shape", {"sphere"}, std::string("sphere"));
    spec.calibration_target.radius_mm = r.Number(*t, "radius_mm", {}, 10, 2000);
  }
  if (auto b = r.Object(root, "intrinsics_board", /*required=*/false)) {
    r.KnownKeys(*b, {"columns", "rows", "square_mm"});
    spec.intrinsics_board.columns = static_cast<int>(r.Integer(*b, "columns", {}, 3, 40));
    spec.intrinsics_board.rows = static_cast<int>(r.Integer(*b, "rows", {}, 3, 40));
    spec.intrinsics_board.square_mm = r.Number(*b, "square_mm", {}, 2, 200);
    if ((spec.intrinsics_board.columns + spec.intrinsics_board.rows) % 2 == 0) {
      // Equal, or both even / both odd: the board then looks the same turned by 180 deg, colours and all.
      r.Fail(*b, "rows", "the board has no defined orientation: one of columns and rows must be even, the other odd");
    }
  }
  check_line(root, "strobe", spec.strobe, "the rig's");
  return spec;
}

std::optional<double> ShutterSpeedSeconds(const std::string& value) {
  std::string v = value;
  if (!v.empty() && (v.back() == 's' || v.back() == '"')) v.pop_back();
  if (v.empty()) return std::nullopt;
  try {
    size_t used = 0;
    size_t slash = v.find('/');
    double t;
    if (slash != std::string::npos) {
      double num = std::stod(v.substr(0, slash), &used);
      if (used != slash) return std::nullopt;
      std::string den_s = v.substr(slash + 1);
      double den = std::stod(den_s, &used);
      if (used != den_s.size() || den <= 0) return std::nullopt;
      t = num / den;
    } else {
      t = std::stod(v, &used);
      if (used != v.size()) return std::nullopt;
    }
    if (!(t > 0 && t < 3600)) return std::nullopt;
    return t;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

}  // namespace facerig
