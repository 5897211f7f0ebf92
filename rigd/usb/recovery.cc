#include "rigd/usb/recovery.h"

#include <fmt/format.h>

#include "common/base/log.h"

namespace facerig::rigd {

RecoveryLadder::RecoveryLadder(PortControl* ports, UsbRecoveryOptions options, EventLog log)
    : ports_(ports), opt_(options), log_(std::move(log)) {}

RecoveryOutcome RecoveryLadder::Recover(CameraWorker& w, const std::string& why) {
  if (!opt_.enabled || !ports_) return RecoveryOutcome::kDisabled;
  const CameraSpec& spec = w.spec();  // its identity; the port it is on now is the snapshot's
  std::shared_ptr<std::mutex> body_mu;
  {
    std::lock_guard lock(mu_);
    auto& m = per_body_[spec.serial];
    if (!m) m = std::make_shared<std::mutex>();
    body_mu = m;
  }
  std::unique_lock body_lock(*body_mu, std::try_to_lock);
  if (!body_lock.owns_lock()) {
    // Another thread is recovering this body: wait for its outcome.
    body_lock.lock();
    if (w.quarantined()) return RecoveryOutcome::kQuarantined;
    if (w.ready()) return RecoveryOutcome::kReset;
  }
  if (w.quarantined()) return RecoveryOutcome::kQuarantined;
  auto log = Logger("rigd.usb");
  auto note = [&](const char* kind, const std::string& msg) {
    log->warn("camera {}: {}", spec.position, msg);
    if (log_) log_(kind, spec.position, msg);
  };
  // 1. Reset the device.
  Status reset = ports_->Reset(w.Snapshot().spec);
  note("usb_reset", reset.ok() ? fmt::format("reset after: {}", why)
                               : fmt::format("reset failed ({}) after: {}", reset.error().message, why));
  if (reset.ok()) {
    SleepUntilMono(NowMono() + MsToNs(opt_.settle_ms));
    if (w.Connect().ok() && w.RefreshStatus().ok()) {
      note("usb_recovered", "answers again after a USB reset");
      return RecoveryOutcome::kReset;
    }
  }
  // 2. Power-cycle its hub port.
  auto port = ports_->PowerCycle(w.Snapshot().spec, opt_.power_off_ms, NowMono() + MsToNs(opt_.reenumerate_s * 1e3));
  note("usb_power_cycle", port.ok() ? fmt::format("hub port power-cycled; the body is back on {}", *port)
                                    : fmt::format("power cycle failed: {}", port.error().message));
  if (port.ok()) {
    if (*port != w.Snapshot().spec.usb_port) w.MovePort(*port);
    if (w.Connect().ok() && w.RefreshStatus().ok()) {
      note("usb_recovered", "answers again after a power cycle of its hub port");
      return RecoveryOutcome::kPowerCycle;
    }
  }
  // 3. Quarantine.
  std::string msg = fmt::format(
      "quarantined: no answer after a USB reset and a hub port power cycle (first "
      "error: {}); check its cable, hub and battery, then run pre-flight",
      why);
  w.Quarantine(msg);
  note("usb_quarantine", msg);
  return RecoveryOutcome::kQuarantined;
}

}  // namespace facerig::rigd
