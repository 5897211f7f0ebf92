// One camera body over USB, behind a small interface (libcamera-style). Built in: "gphoto2" (libgphoto2,
// real bodies or its Directory Browse camera on a disk: port); plug-in backends bring their own (the
// sim's, rigd/sim). A Camera is used from one thread only: its CameraWorker's.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/base/result.h"
#include "common/base/time.h"
#include "common/rig/rig_spec.h"

namespace facerig::rigd {

struct CameraIdentity {
  std::string serial;  // as the body reports it ("" if it cannot)
  std::string model;
  std::string port;
};

struct CameraStatus {
  double battery_percent = -1;  // -1: not reported
  double card_free_mb = -1;     // -1: not reported
  std::map<std::string, std::string> settings;  // exposure settings by libgphoto2 widget name
};

// A body that stopped answering over USB (gone or hung), as opposed to a refused or failed request: what
// takes it offline and what the USB recovery ladder acts on.
inline bool IsTransportError(const Error& e) { return e.code == ErrorCode::kUnavailable || e.code == ErrorCode::kTimeout; }

struct CardFile {
  std::string folder;  // "/DCIM/100CANON"
  std::string name;    // "IMG_0042.JPG"
  uint64_t bytes = 0;  // 0 when not known
  bool operator==(const CardFile&) const = default;
};

class Camera {
 public:
  virtual ~Camera() = default;
  // Connects to the body on the spec's port and says who answered; the caller checks the serial.
  virtual Result<CameraIdentity> Open() = 0;
  virtual void Close() = 0;
  virtual Result<CameraStatus> GetStatus() = 0;
  virtual Status SetSetting(const std::string& key, const std::string& value) = 0;
  // Remote release over USB (PTP); exposure follows after the body's lag.
  virtual Status TriggerCapture() = 0;
  // All image files on the card, sorted by folder and name.
  virtual Result<std::vector<CardFile>> ListFiles() = 0;
  // Waits for the body's next FILE_ADDED event until `deadline`; nullopt on timeout.
  virtual Result<std::optional<CardFile>> WaitFileAdded(MonoNs deadline) = 0;
  virtual Result<std::string> ReadFile(const CardFile& file) = 0;
  // Receives a file's bytes in order, piece by piece, as they come off the bus; an error from it ends
  // the transfer with that error.
  using PieceSink = std::function<Status(std::string_view piece)>;
  // Reads `file`, handing its bytes to `sink` as they arrive, so that the host can write them while the
  // rest is still on the bus. This default reads the file whole and hands it over at once.
  virtual Status ReadFileTo(const CardFile& file, const PieceSink& sink) {
    FR_ASSIGN_OR_RETURN(std::string data, ReadFile(file));
    return sink(data);
  }
  virtual Status DeleteFile(const CardFile& file) = 0;
  // The body re-enumerated at another libgphoto2 port (after a power cycle); the next Open() uses it.
  virtual void SetPort(const std::string& port) { (void)port; }
};

// The built-in backends by name: "gphoto2". Plug-in cameras (the sim's) come from their RigBackend
// (rigd/backend/rig_backend.h).
Result<std::unique_ptr<Camera>> CreateCamera(const std::string& name, const CameraSpec& spec);
std::vector<std::string> CameraNames();

Result<std::unique_ptr<Camera>> MakeGphoto2Camera(const CameraSpec& spec);

}  // namespace facerig::rigd
