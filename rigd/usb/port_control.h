// The host side of a body's USB connection: what rigd can do to a camera that stopped answering, short
// of a person unplugging it. Implementations, registered by name:
//   "libusb"  libusb-1.0: libusb_reset_device on the body's device; for a power cycle, the USB hub class
//             requests ClearPortFeature(PORT_POWER) / SetPortFeature(PORT_POWER) on the port of the hub
//             the body hangs off (hubs with per-port power switching; uhubctl lists which), then waits
//             for the body to re-enumerate on that physical port and returns its new libgphoto2 port;
//   "none"    no recovery: every step fails (the ladder quarantines at once).
// Plug-in backends bring their own (the sim's acts on hw_sim's bodies: hang faults with a cure).
// Permissions: the udev rule in deploy/udev gives the rigd group write access to the bodies and hubs.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/base/time.h"
#include "common/rig/rig_spec.h"

namespace facerig::rigd {

class PortControl {
 public:
  virtual ~PortControl() = default;
  virtual std::string name() const = 0;
  // Resets the body's USB device; it re-enumerates at the same address.
  virtual Status Reset(const CameraSpec& camera) = 0;
  // Switches the power of the body's hub port off for `off_ms`, then on, and waits until `deadline` for
  // the body to come back. Returns its libgphoto2 port ("usb:BBB,DDD"), which may have a new address.
  virtual Result<std::string> PowerCycle(const CameraSpec& camera, double off_ms, MonoNs deadline) = 0;
};

// The built-in backends: "libusb", "none".
Result<std::unique_ptr<PortControl>> CreatePortControl(const std::string& name);
std::vector<std::string> PortControlNames();

}  // namespace facerig::rigd
