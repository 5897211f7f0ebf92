#include "rigd/usb/port_control.h"

#include <fmt/format.h>
#include <libusb-1.0/libusb.h>

#include <cstdio>

namespace facerig::rigd {
namespace {

// USB 2.0 hub class: port features (USB 2.0 spec 11.24.2).
constexpr uint8_t kHubPortRequestType =
    static_cast<uint8_t>(LIBUSB_REQUEST_TYPE_CLASS) | static_cast<uint8_t>(LIBUSB_RECIPIENT_OTHER);  // to a port
constexpr uint16_t kPortPower = 8;

struct BusAddress {
  int bus = 0, address = 0;
};

std::optional<BusAddress> ParsePort(const std::string& port) {
  BusAddress b;
  if (std::sscanf(port.c_str(), "usb:%d,%d", &b.bus, &b.address) == 2 && b.bus > 0 && b.address > 0) return b;
  return std::nullopt;
}

std::string UsbError(int rc) { return libusb_error_name(rc); }

class LibusbPortControl : public PortControl {
 public:
  ~LibusbPortControl() override {
    if (ctx_) libusb_exit(ctx_);
  }
  Status Init() {
    int rc = libusb_init(&ctx_);
    if (rc != 0) return MakeError(ErrorCode::kUnavailable, "libusb_init: " + UsbError(rc));
    return OkStatus();
  }
  std::string name() const override { return "libusb"; }

  Status Reset(const CameraSpec& camera) override {
    FR_ASSIGN_OR_RETURN(BusAddress at, Address(camera));
    libusb_device** list = nullptr;
    ssize_t n = libusb_get_device_list(ctx_, &list);
    Status result = MakeError(ErrorCode::kUnavailable, fmt::format("no USB device at {}", camera.usb_port));
    for (ssize_t i = 0; i < n; ++i) {
      if (libusb_get_bus_number(list[i]) != at.bus || libusb_get_device_address(list[i]) != at.address) continue;
      libusb_device_handle* h = nullptr;
      int rc = libusb_open(list[i], &h);
      if (rc != 0) {
        result = MakeError(ErrorCode::kPermissionDenied,
                           fmt::format("cannot open {}: {} (see deploy/udev for the rigd group's access)",
                                       camera.usb_port, UsbError(rc)));
        break;
      }
      rc = libusb_reset_device(h);
      libusb_close(h);
      result = rc == 0 || rc == LIBUSB_ERROR_NOT_FOUND  // NOT_FOUND: it re-enumerated as a new device
                   ? OkStatus()
                   : MakeError(ErrorCode::kIo, fmt::format("reset of {}: {}", camera.usb_port, UsbError(rc)));
      break;
    }
    libusb_free_device_list(list, 1);
    return result;
  }

  Result<std::string> PowerCycle(const CameraSpec& camera, double off_ms, MonoNs deadline) override {
    FR_ASSIGN_OR_RETURN(BusAddress at, Address(camera));
    libusb_device** list = nullptr;
    ssize_t n = libusb_get_device_list(ctx_, &list);
    uint8_t path[8];
    int depth = 0;
    Status st = MakeError(ErrorCode::kUnavailable, fmt::format("no USB device at {}", camera.usb_port));
    for (ssize_t i = 0; i < n; ++i) {
      libusb_device* d = list[i];
      if (libusb_get_bus_number(d) != at.bus || libusb_get_device_address(d) != at.address) continue;
      depth = libusb_get_port_numbers(d, path, sizeof path);
      libusb_device* hub = libusb_get_parent(d);
      const uint8_t port = libusb_get_port_number(d);
      if (!hub || depth <= 0) {
        st = MakeError(ErrorCode::kFailedPrecondition, fmt::format("{} is not behind a hub", camera.usb_port));
        break;
      }
      libusb_device_handle* h = nullptr;
      int rc = libusb_open(hub, &h);
      if (rc != 0) {
        st = MakeError(ErrorCode::kPermissionDenied,
                       fmt::format("cannot open the hub of {}: {} (see deploy/udev)", camera.usb_port, UsbError(rc)));
        break;
      }
      rc = libusb_control_transfer(h, kHubPortRequestType, LIBUSB_REQUEST_CLEAR_FEATURE, kPortPower, port, nullptr, 0,
                                   1000);
      if (rc >= 0) {
        SleepUntilMono(NowMono() + MsToNs(off_ms));
        rc = libusb_control_transfer(h, kHubPortRequestType, LIBUSB_REQUEST_SET_FEATURE, kPortPower, port, nullptr, 0,
                                     1000);
      }
      libusb_close(h);
      st = rc >= 0 ? OkStatus()
                   : MakeError(ErrorCode::kIo, fmt::format("hub port {} power switching for {}: {} (the hub may not "
                                                           "switch per-port power)",
                                                           port, camera.usb_port, UsbError(rc)));
      break;
    }
    libusb_free_device_list(list, 1);
    FR_RETURN_IF_ERROR(st);
    // The body comes back on the same physical port, usually at a new address.
    while (NowMono() < deadline) {
      SleepUntilMono(NowMono() + MsToNs(200));
      n = libusb_get_device_list(ctx_, &list);
      std::string found;
      for (ssize_t i = 0; i < n && found.empty(); ++i) {
        uint8_t p[8];
        int dd = libusb_get_port_numbers(list[i], p, sizeof p);
        if (libusb_get_bus_number(list[i]) == at.bus && dd == depth && std::equal(p, p + dd, path)) {
          found = fmt::format("usb:{:03d},{:03d}", at.bus, libusb_get_device_address(list[i]));
        }
      }
      libusb_free_device_list(list, 1);
      if (!found.empty()) return found;
    }
    return MakeError(ErrorCode::kTimeout, fmt::format("the body on {} did not come back after its port's power "
                                                      "cycle",
                                                      camera.usb_port));
  }

 private:
  Result<BusAddress> Address(const CameraSpec& camera) {
    auto a = ParsePort(camera.usb_port);
    if (!a) return MakeError(ErrorCode::kInvalidArgument, fmt::format("{} is not a usb:BBB,DDD port", camera.usb_port));
    return *a;
  }
  libusb_context* ctx_ = nullptr;
};

class NoPortControl : public PortControl {
 public:
  std::string name() const override { return "none"; }
  Status Reset(const CameraSpec&) override {
    return MakeError(ErrorCode::kUnavailable, "USB recovery is off (backends.usb_control none)");
  }
  Result<std::string> PowerCycle(const CameraSpec&, double, MonoNs) override {
    return MakeError(ErrorCode::kUnavailable, "USB recovery is off (backends.usb_control none)");
  }
};

}  // namespace

std::vector<std::string> PortControlNames() { return {"libusb", "none"}; }

Result<std::unique_ptr<PortControl>> CreatePortControl(const std::string& name) {
  if (name == "libusb") {
    auto p = std::make_unique<LibusbPortControl>();
    FR_RETURN_IF_ERROR(p->Init());
    return std::unique_ptr<PortControl>(std::move(p));
  }
  if (name == "none") return std::unique_ptr<PortControl>(new NoPortControl());
  return MakeError(ErrorCode::kNotFound, fmt::format("no built-in usb_control backend '{}' (libusb, none)", name));
}

}  // namespace facerig::rigd
