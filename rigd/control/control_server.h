// The control socket: a Unix stream socket (file mode from the config, 0660 by default) and, optionally,
// a TCP listener on 127.0.0.1 whose every request must carry the token. One thread per connection runs
// its requests in order; "subscribe" turns a connection into a stream of event lines.
//
// No client can crash, freeze or starve the daemon through it:
//   - a request that cannot be parsed, or a handler that throws, gets an error reply; nothing escapes a
//     connection's thread;
//   - events go to each subscriber through its own bounded queue and writer thread: Publish never
//     waits for a socket, and a subscriber whose queue passes max_queued_bytes (it stopped reading) loses
//     what it has not read and gets a final {"event": "lagged"}; the subscription then ends (cut off
//     after 5 s if it does not read even that);
//   - at most max_connections connections at once (the next gets an error line and is closed); a
//     connection that sends nothing for idle_timeout_s (and is not subscribed) is closed;
//   - the accept loop re-arms after any error (e.g. out of file descriptors) and finished connections
//     are reaped every second, so the daemon answers again once clients leave.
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
    int max_connections = 32;      // open connections (both listeners together)
    double idle_timeout_s = 600;   // a connection silent this long (not subscribed) is closed
    size_t max_queued_bytes = 4 << 20;  // per subscriber: events not yet written before it is dropped
  };
  ControlServer(Options options, CommandRegistry* registry);
  ~ControlServer();

  Status Start();
  // Stops accepting, closes every connection, joins their threads.
  void Stop();
  // Sends `event` as one line to every subscriber (drops subscribers that cannot keep up).
  void Publish(const nlohmann::json& event);
  size_t subscribers() const;
  size_t connections() const;  // open connections

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Compares without leaking the position of the first difference.
bool ConstantTimeEquals(const std::string& a, const std::string& b);

}  // namespace facerig::rigd
