// The physical rig: camera models, the 68 camera bodies (serial, position, USB port, GPIO wiring) and the
// GPIO chips. Shared by rigd (which drives it), hw_sim (which simulates it) and recon (which names views).
//
// Wiring per camera: `focus` (half-press, held to keep the body awake) and `release` (full press) are
// outputs; `feedback` is the hot-shoe X-sync input whose edge marks the exposure instant. The rig's
// `strobe` output (optional) fires the flash units: its rising edge is the flash, which flash-window
// sync puts where every open shutter sees it.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/config/config_reader.h"

namespace facerig {

struct CameraModel {
  std::string name;          // as libgphoto2 names it, e.g. "Canon EOS 5DS R"
  int width_px = 0;          // full-resolution image size
  int height_px = 0;
  double jpeg_mb = 0;        // typical size of one full-resolution JPEG, MB
  double nominal_lag_ms = 0; // typical release-to-exposure shutter lag when awake
  // The lens and sensor the rig was designed with (nominal: a real lens is within about 1 % of its
  // marked focal length). 0 = not given. Nominal focal length in pixels = lens_mm / sensor_width_mm *
  // width_px.
  double lens_mm = 0;
  double sensor_width_mm = 0;
  double NominalFocalPx() const { return lens_mm > 0 && sensor_width_mm > 0 ? lens_mm / sensor_width_mm * width_px : 0; }
};

// Where the rig's design puts a camera (world = rig frame, mm: +y up, the subject faces +z). The camera
// looks from `center_mm` at `aim_mm` without roll (image x along aim x up, image y down). Mounted
// cameras deviate from it by a few mm and about a degree: calibration from images measures them.
struct NominalPose {
  double center_mm[3] = {0, 0, 0};
  double aim_mm[3] = {0, 0, 0};
};

// The object photographed for the geometric calibration of the rig (recon calibrate): a sphere of
// known radius carrying a dense random speckle (features from every side). Its size gives the metric
// scale.
struct CalibrationTarget {
  std::string shape = "sphere";
  double radius_mm = 0;  // 0 = the rig has no target
};

// The printed chessboard held before each body in turn for its intrinsic calibration (recon
// calibrate-intrinsics): `columns` x `rows` inner corners (where four squares meet), squares of
// `square_mm`, on a white field at least one square wide around them.
struct IntrinsicsBoard {
  int columns = 0, rows = 0;  // inner corners; 0 = the rig has no board
  double square_mm = 0;
  double width_mm() const { return (columns + 3) * square_mm; }  // the printed field, margin included
  double height_mm() const { return (rows + 3) * square_mm; }
};

// How a body releases its shutter (a body setting, made through libgphoto2 config):
//   viewfinder     the mirror flips up on each release;
//   mirror_lockup  a first release press raises the mirror, the next one exposes;
//   live_view      the mirror stays up; the release only runs the shutter.
enum class DriveMode { kViewfinder, kMirrorLockup, kLiveView };
const std::vector<std::string>& DriveModeNames();  // "viewfinder", "mirror_lockup", "live_view"
Result<DriveMode> ParseDriveMode(const std::string& name);
std::string DriveModeName(DriveMode mode);

struct GpioLine {
  std::string chip;  // gpiochip name ("gpiochip1")
  int offset = -1;   // line offset within the chip
  bool operator<(const GpioLine& o) const { return chip < o.chip || (chip == o.chip && offset < o.offset); }
  bool operator==(const GpioLine& o) const { return chip == o.chip && offset == o.offset; }
};

struct GpioChip {
  std::string name;
  int num_lines = 0;
};

struct CameraSpec {
  int index = 0;          // 0-based position in the rig list; the view id in exports
  std::string serial;     // body serial number; rigd refuses a body that reports another
  std::string model;      // key into RigSpec::models
  std::string position;   // stable name of the mount ("F00".."F29" frontal, "S00".."S37" side)
  std::string usb_port;   // libgphoto2 port ("usb:001,004"), or "disk:/path" for tests
  int usb_bus = 0;        // USB bus number, from the port or given; downloads are bounded per bus
  std::optional<GpioLine> focus;
  std::optional<GpioLine> release;
  std::optional<GpioLine> feedback;
  std::optional<NominalPose> nominal;  // "nominal": {"center_mm": [x, y, z], "aim_mm": [x, y, z]}
};

struct RigSpec {
  std::string name;
  std::map<std::string, CameraModel> models;
  std::vector<GpioChip> chips;
  std::vector<CameraSpec> cameras;
  std::optional<GpioLine> strobe;  // the flash trigger line ("strobe" at the document root)
  CalibrationTarget calibration_target;  // "calibration_target" at the document root
  IntrinsicsBoard intrinsics_board;      // "intrinsics_board" at the document root

  const CameraModel& ModelOf(const CameraSpec& c) const { return models.at(c.model); }
  // The camera with this serial or position name; nullptr if none.
  const CameraSpec* Find(const std::string& serial_or_position) const;
};

// Reads `models`, `gpio` and `cameras` of the document root, validating: unique serials, positions and
// USB ports; known models; every GPIO line on a declared chip, within range and used only once; a
// release line for every camera when `require_gpio`. Errors go to the reader (see ConfigReader).
RigSpec ReadRigSpec(ConfigReader& reader, bool require_gpio);

// The exposure time of a libgphoto2 "shutterspeed" value ("1/125", "0.3", "2", "1/10s"), in seconds;
// nullopt for "bulb", "auto" or anything else that is not a time.
std::optional<double> ShutterSpeedSeconds(const std::string& value);

// The bus number of a libgphoto2 "usb:BBB,DDD" port, or nullopt.
std::optional<int> UsbBusOfPort(const std::string& port);

// What one capture puts on each USB bus: its bodies and their JPEGs' typical size (CameraModel::jpeg_mb).
struct UsbBusLoad {
  int bus = 0;
  int cameras = 0;
  double mb = 0;  // MB per capture
};
// One entry per bus the rig's cameras use, in bus order.
std::vector<UsbBusLoad> UsbBusLoads(const RigSpec& rig);
// The best fraction of the buses' aggregate bandwidth a download can use when the buses are equally
// fast: a capture's download ends with its busiest bus, so it is mean load / busiest load (1 = even).
double UsbBalance(const std::vector<UsbBusLoad>& loads);

}  // namespace facerig
