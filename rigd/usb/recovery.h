// The recovery ladder for a body that stopped answering over USB (the most common rig failure: a hung
// DSLR on a hub), mildest step first:
//   1. reset its USB device (PortControl::Reset), reconnect;
//   2. power-cycle its hub port (PortControl::PowerCycle), wait for it to re-enumerate, reconnect;
//   3. quarantine it: CameraWorker::Quarantine, named in pre-flight until it answers again.
// Every step is logged and stored as an event (usb_reset, usb_power_cycle, usb_quarantine). One body
// climbs the ladder at a time per body (a second caller waits for the first's outcome); different
// bodies recover in parallel.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "rigd/camera/camera_worker.h"
#include "rigd/config/daemon_config.h"
#include "rigd/usb/port_control.h"

namespace facerig::rigd {

enum class RecoveryOutcome { kReset, kPowerCycle, kQuarantined, kDisabled };

class RecoveryLadder {
 public:
  // `log(kind, camera position, message)` records each step (the store's event log).
  using EventLog = std::function<void(const std::string&, const std::string&, const std::string&)>;
  RecoveryLadder(PortControl* ports, UsbRecoveryOptions options, EventLog log);

  // Brings `w` back or quarantines it. kReset / kPowerCycle: the body answers again (Connect() ok).
  RecoveryOutcome Recover(CameraWorker& w, const std::string& why);

 private:
  PortControl* ports_;
  UsbRecoveryOptions opt_;
  EventLog log_;
  std::mutex mu_;
  std::map<std::string, std::shared_ptr<std::mutex>> per_body_;
};

}  // namespace facerig::rigd
