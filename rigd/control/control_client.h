// A blocking client of the control socket (rigctl and tests): one request line, one response line.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "common/base/result.h"
#include "rigd/control/protocol.h"

namespace facerig::rigd {

class ControlClient {
 public:
  // "unix:/path" or a plain path, or "tcp:127.0.0.1:7470" (then `token` is sent with each request).
  static Result<std::unique_ptr<ControlClient>> Connect(const std::string& address, const std::string& token = "");
  ~ControlClient();
  Result<Response> Call(const std::string& command, const nlohmann::json& arguments = nlohmann::json::object());
  // Sends a raw line (tests of hostile input) and reads one reply line.
  Result<std::string> RawCall(const std::string& line);
  // Subscribes and calls `on_event` for each event line until it returns false or the socket closes.
  // since >= 0: first the events after that id still in rigd's history (a resume after `lagged`, whose
  // "resume_id" is the id to pass).
  Status Subscribe(const std::function<bool(const nlohmann::json&)>& on_event, int64_t since = -1);

 private:
  struct Impl;
  explicit ControlClient(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace facerig::rigd
