// The rig's hardware as rigd drives it, assembled from the config's backend names: one CameraWorker per
// body, the trigger, the exposure feedback, the stage (who poses the subject) and the free-space probe
// of the image storage. With the sim backends it also owns the hw_sim world they share.
#pragma once

#include <filesystem>
#include <memory>
#include <vector>

#include "hw_sim/rig/sim_world.h"
#include "rigd/camera/camera_worker.h"
#include "rigd/config/daemon_config.h"
#include "rigd/download/downloader.h"
#include "rigd/feedback/feedback.h"
#include "rigd/trigger/trigger.h"
#include "rigd/usb/port_control.h"
#include "rigd/usb/recovery.h"

namespace facerig::rigd {

// What is in front of the rig. "none" (a person follows the operator's prompt) or "sim" (hw_sim poses).
class Stage {
 public:
  virtual ~Stage() = default;
  virtual void Pose(const std::string& subject, const std::string& expression) = 0;
  // The rig's calibration target in placement `pose` (0, 1, ...) instead of a subject (the operator
  // places it as prompted; the sim stage places it).
  virtual void PoseTarget(int pose) { (void)pose; }
  // Writes what the rig photographed as ground truth into `dir` (the sim stage; a person has none).
  virtual Status ExportTruth(const std::filesystem::path& dir) { (void)dir; return OkStatus(); }
  virtual bool has_truth() const { return false; }
};

struct Hardware {
  std::unique_ptr<sim::SimWorld> world;  // sim backends only
  std::vector<std::unique_ptr<CameraWorker>> cameras;
  std::unique_ptr<Trigger> trigger;
  std::unique_ptr<Feedback> feedback;
  std::unique_ptr<Stage> stage;
  std::unique_ptr<PortControl> ports;  // USB reset / hub port power (backends.usb_control)
  FreeSpaceFn free_space;

  std::vector<CameraWorker*> camera_ptrs() const;
};

// Builds the backends; cameras start offline (Connect() happens in preflight or on first use).
Result<std::unique_ptr<Hardware>> BuildHardware(const DaemonConfig& config);

// The recovery ladder over `hw`'s port control, logging each step through `log`.
std::unique_ptr<RecoveryLadder> MakeRecoveryLadder(const DaemonConfig& config, Hardware* hw, RecoveryLadder::EventLog log);

}  // namespace facerig::rigd
