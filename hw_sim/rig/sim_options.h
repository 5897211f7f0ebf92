// Options of the simulated rig (the "sim" section of a rigd config). Times in ms, sizes in MB.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/config/config_reader.h"
#include "hw_sim/rig/photometry.h"
#include "hw_sim/rig/shutter_timing.h"

namespace facerig::sim {

// Fault kinds a sim camera, bus or host can be given (config "faults" or control "sim-fault").
//   disconnect      the body is gone: USB calls fail, it does not expose
//   hang            the body stops answering USB (calls time out); it still exposes
//   corrupt_file    the next `count` files are written truncated
//   missed_trigger  the next `count` release pulses are ignored
//   card_full       the card reports no free space; the body refuses to shoot
//   host_disk_full  the host's image storage reports no free space
//   slow_bus        the camera's USB bus runs at `factor` of its bandwidth
//   wrong_serial    the body reports a serial other than the configured one
//   lag_shift       the body's release lag moves by `shift_ms` while the fault holds (a body warming up,
//                   a lens or firmware change since the lag calibration)
enum class FaultKind {
  kDisconnect,
  kHang,
  kCorruptFile,
  kMissedTrigger,
  kCardFull,
  kHostDiskFull,
  kSlowBus,
  kWrongSerial,
  kLagShift,
  kSlowCard
};

const std::vector<std::string>& FaultKindNames();
Result<FaultKind> ParseFaultKind(const std::string& name);
std::string FaultKindName(FaultKind kind);

// What brings a hung body back (hang faults): nothing, a USB reset of the device, or switching its hub
// port's power off and on (a firmware lock-up only a power cycle clears).
enum class Cure { kNone, kReset, kPowerCycle };

struct Fault {
  FaultKind kind = FaultKind::kDisconnect;
  std::string camera;   // serial or position of the target body; empty for host_disk_full
  int count = 1;        // corrupt_file / missed_trigger: how many shots it affects
  double factor = 0.05; // slow_bus: fraction of the bus bandwidth left
  Cure cure = Cure::kNone;  // hang: "cure" = "none" | "reset" | "power_cycle"
  double shift_ms = 0;      // lag_shift: added to the body's lag, ms
  double delay_ms = 0;      // slow_card: added to the card write of each of `count` shots, ms
};

// A camera knocked out of place after the rig was calibrated: its centre shifted (world, mm) and the
// body turned about its own x, y, z axes (deg). Config: "moved_cameras": {"F07": {"shift_mm": [3, 0, 0],
// "rotate_deg": [0, 0.3, 0]}}.
struct MovedCamera {
  double shift_mm[3] = {0, 0, 0};
  double rotate_deg[3] = {0, 0, 0};
};

struct SimOptions {
  uint64_t seed = 1;               // seeds per-unit lag offsets, jitter and image content
  double image_scale = 1.0 / 16;   // linear image size factor against full resolution (1 = 8K/5K bodies)
  double unit_lag_spread_ms = 4;   // per-body lag offset, uniform in +-spread around the model's lag
  double jitter_ms = -1;           // per-shot lag spread (sd, ms) for every body; < 0: the body model's
                                   //   measured spread in its drive mode (shutter_timing.h)
  // Per body model (libgphoto2 name): lag and spread per drive mode, replacing DefaultShutterTiming's
  // entries it names. Config: "timing": {"Canon EOS 5DS R": {"viewfinder": {"lag_ms": 55, "jitter_ms": 3}}}
  std::map<std::string, ShutterTimingTable> timing;
  double flash_duration_ms = 1.0;  // the strobe's light pulse (t.1 time), from the strobe line's edge
  double ambient_light = 0.03;     // with the rig lit by strobes: a frame that missed the flash gets this
  // How bodies and flash heads differ in exposure and colour (photometry.h). Config: "photometry":
  // {"body_ev_sd": 0.05, ...} with PhotometryOptions' field names, or "identical" for none.
  PhotometryOptions photometry;
                                   //   fraction of a normal exposure (the modelling lights)
  double sleep_after_s = 30;       // a body without focus held falls asleep after this long
  double sleep_extra_ms = 180;     // extra shutter lag of a sleeping body
  double bus_mb_per_s = 35;        // effective USB 2.0 throughput shared by the bodies of one bus
  double write_ms = 150;           // time from exposure until the file is on the card
  double card_mb = 32000;          // card capacity
  double battery_percent = 92;     // reported battery level
  double usb_timeout_ms = 1500;    // how long a call to a hung body takes to fail
  double usb_release_min_ms = 2;   // PTP remote release (trigger "usb"): latency before the shutter
  double usb_release_max_ms = 35;  //   sequence starts, uniform in [min, max] per shot
  double motion_mm_per_s = 0;      // subject drift speed during a capture (renders use it)
  std::string card_dir = "sim/cards";  // cards as folders, relative to the daemon's state dir
  std::string images = "render";   // "render" (hw_sim/render: the subject as the rig sees it) | "pattern"
  int mesh_levels = 2;             // skin subdivision for renders (4 = full setting)
  int supersample = 2;             // render samples per pixel axis
  int truth_texture = 1024;        // ground-truth map size written beside each capture
  std::string ict_dir;             // ICT FaceKit folder ("" = ../shared/ict-facekit as built); relative
                                   // to the config file's folder
  std::string expressions_file = "expressions.json";  // relative to the config file's folder
  std::vector<Fault> faults;       // faults active from the start
  std::map<std::string, MovedCamera> moved_cameras;  // by position; renders see them moved

  Status Check() const;
  // The timing of `model` in `mode`: `timing` if it names them, else DefaultShutterTiming; jitter_ms >= 0
  // replaces the spread.
  ShutterTiming TimingOf(const std::string& model, double nominal_lag_ms, DriveMode mode) const;
};

// Reads a "sim" object; errors go to the reader.
SimOptions ReadSimOptions(ConfigReader& reader, const ConfigReader::Node& node);
// Reads one fault object ({"kind","camera","count","factor"}).
Fault ReadFault(ConfigReader& reader, const ConfigReader::Node& node);

}  // namespace facerig::sim
