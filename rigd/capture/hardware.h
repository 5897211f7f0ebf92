// The rig's hardware as rigd drives it, assembled from the config's backend names: one CameraWorker per
// body, the trigger, the exposure feedback, the stage (who poses the subject) and the free-space probe
// of the image storage. When the config names a plug-in backend (rigd/backend/rig_backend.h), it also owns
// that backend's running instance, whose state its parts share.
#pragma once

#include <filesystem>
#include <memory>
#include <vector>

#include "rigd/backend/rig_backend.h"
#include "rigd/camera/camera_worker.h"
#include "rigd/config/daemon_config.h"
#include "rigd/download/downloader.h"
#include "rigd/feedback/feedback.h"
#include "rigd/trigger/trigger.h"
#include "rigd/usb/port_control.h"
#include "rigd/usb/recovery.h"

namespace facerig::rigd {

struct Hardware {
  std::unique_ptr<RigBackend> backend;  // the plug-in the config names (null: built-in parts only); first,
                                        //   so that it outlives the parts it made
  std::vector<std::unique_ptr<CameraWorker>> cameras;
  std::unique_ptr<Trigger> trigger;
  std::unique_ptr<Feedback> feedback;
  std::unique_ptr<Stage> stage;
  std::unique_ptr<PortControl> ports;  // USB reset / hub port power (backends.usb_control)
  FreeSpaceFn free_space;
  double image_bytes_scale = 1.0;  // a body's JPEG against its model's jpeg_mb (RigBackend::image_bytes_scale)

  std::vector<CameraWorker*> camera_ptrs() const;
};

// Builds the backends; cameras start offline (Connect() happens in preflight or on first use).
Result<std::unique_ptr<Hardware>> BuildHardware(const DaemonConfig& config);

// The recovery ladder over `hw`'s port control, logging each step through `log`.
std::unique_ptr<RecoveryLadder> MakeRecoveryLadder(const DaemonConfig& config, Hardware* hw, RecoveryLadder::EventLog log);

}  // namespace facerig::rigd
