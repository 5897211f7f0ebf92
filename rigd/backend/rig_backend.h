// Plug-in backends: hardware behind rigd's interfaces that rigd's core does not build in (libcamera's
// pipeline handlers, with hw_sim's simulated rig as its "virtual" pipeline). A plug-in registers, through
// one hook (RegisterBackend), its name, the parts it offers (cameras, trigger, exposure feedback, stage,
// USB port control), its own section of rigd.json and its control commands. When the config names it,
// BuildHardware (rigd/capture/hardware.h) creates one RigBackend, asks it for those parts and keeps it
// alive for as long as they live (they share its state: the sim's world).
//
// The core (config, camera, trigger, feedback, usb, download, capture, control, daemon) links no
// plug-in; the rigd executable links the ones its build enables (FACERIG_SIM_BACKEND for "sim") and calls
// their hooks before loading the config.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "rigd/camera/camera.h"
#include "rigd/config/daemon_config.h"
#include "rigd/control/protocol.h"
#include "rigd/feedback/feedback.h"
#include "rigd/trigger/trigger.h"
#include "rigd/usb/port_control.h"

namespace facerig::rigd {

// What is in front of the rig: a person who follows the operator's prompt (no plug-in: nothing to do)
// or a plug-in that poses a subject (the sim's stage).
class Stage {
 public:
  virtual ~Stage() = default;
  virtual void Pose(const std::string& subject, const std::string& expression) = 0;
  // The rig's calibration target in placement `pose` (0, 1, ...) instead of a subject (the operator
  // places it as prompted; the sim stage places it).
  virtual void PoseTarget(int pose) { (void)pose; }
  // The intrinsics board held before a body, shot `shot` (0, 1, ...) of its sequence (an operator
  // holds it as prompted; the sim stage holds one before every body, see hw_sim/render/board.h).
  virtual void PoseBoard(int shot) { (void)shot; }
  // Writes what the rig photographed as ground truth into `dir` (the sim stage; a person has none).
  virtual Status ExportTruth(const std::filesystem::path& dir) {
    (void)dir;
    return OkStatus();
  }
  virtual bool has_truth() const { return false; }
};

// One running instance of a plug-in. Each Make* is called only for the parts the config names it for
// (and that its ConfigExtension declares); the defaults refuse.
class RigBackend {
 public:
  virtual ~RigBackend() = default;
  virtual std::string name() const = 0;

  virtual Result<std::unique_ptr<Camera>> MakeCamera(const CameraSpec& spec);
  // `context` as for the built-in triggers (the rig, the camera workers, realtime, pulse width).
  virtual Result<std::unique_ptr<Trigger>> MakeTrigger(const TriggerContext& context);
  virtual Result<std::unique_ptr<Feedback>> MakeFeedback(const RigSpec& rig);
  virtual Result<std::unique_ptr<Stage>> MakeStage();
  virtual Result<std::unique_ptr<PortControl>> MakePortControl();

  // Free bytes under the image storage as the plug-in wants them seen (a simulated full disk); nullopt:
  // ask the file system.
  virtual std::optional<uint64_t> FreeBytesOverride() const { return std::nullopt; }
  // A body's JPEG size relative to its model's `jpeg_mb` in the rig file (the sim renders small images);
  // the disk-space checks use it.
  virtual double image_bytes_scale() const { return 1.0; }

  // The plug-in's control commands (the sim's `sim-fault`, `sim-clear`); `log` writes an audit event.
  using EventLog = std::function<void(const std::string& kind, const std::string& camera, const std::string& message)>;
  virtual void RegisterCommands(CommandRegistry& registry, EventLog log) { (void)registry, (void)log; }
};

struct BackendProvider {
  ConfigExtension config;  // its name, the backends fields it fills and its section of rigd.json
  std::function<Result<std::unique_ptr<RigBackend>>(const DaemonConfig& config)> create;
};

// The one hook of a plug-in: registers its config extension (for every later LoadDaemonConfig) and its
// factory. Call before loading a config; thread-safe.
void RegisterBackend(BackendProvider provider);
// Whether `name` is a registered plug-in.
bool IsPluginBackend(const std::string& name);
// Creates the running instance of plug-in `name` for `config`.
Result<std::unique_ptr<RigBackend>> CreateBackend(const std::string& name, const DaemonConfig& config);

}  // namespace facerig::rigd
