// The control socket: a Unix stream socket (file mode from the config, 0660 by default) and, optionally,
// a TCP listener on 127.0.0.1 whose every request must carry the token. One thread per connection runs
// its requests in order; "subscribe" turns a connection into a stream of event lines.
#pragma once

#include <atomic>
#include <filesystem>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "common/base/result.h"
#include "rigd/control/protocol.h"

namespace facerig::rigd {

class ControlServer {
 public:
  struct Options {
    std::filesystem::path socket;  // Unix socket path
    int socket_mode = 0660;
    bool tcp_enabled = false;
    int tcp_port = 7470;
    std::string token;             // TCP only
    size_t max_line_bytes = 65536;
  };
  ControlServer(Options options, CommandRegistry* registry);
  ~ControlServer();

  Status Start();
  // Stops accepting, closes every connection, joins their threads.
  void Stop();
  // Sends `event` as one line to every subscriber (drops subscribers that cannot keep up).
  void Publish(const nlohmann::json& event);
  size_t subscribers() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Compares without leaking the position of the first difference.
bool ConstantTimeEquals(const std::string& a, const std::string& b);

}  // namespace facerig::rigd
