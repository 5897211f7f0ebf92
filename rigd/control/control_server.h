// The control socket: a Unix stream socket (file mode from the config, 0660 by default) and, optionally,
// a TCP listener on 127.0.0.1 whose every request must carry the token. "subscribe" turns a connection
// into a stream of event lines.
//
// Threads, fixed whatever the number of clients: one Boost.Asio I/O thread does every socket read and
// write asynchronously; handlers run on two bounded pools, `read_threads` for read commands and
// `rig_threads` for commands that move hardware (CommandKind), so a console polling `status` never waits
// behind a capture and a capture never waits behind readers. A connection has at most one request in
// flight; its replies and events go out through one queue, in order.
//
// No client can crash, freeze or starve the daemon through it:
//   - a request that cannot be parsed, or a handler that throws, gets an error reply;
//   - Publish only queues: each subscriber has a queue of at most max_queued_bytes; one that falls
//     behind loses what it has not read, gets a final {"event": "lagged", "resume_id": N} and is
//     unsubscribed (cut off after 5 s if it does not read even that). Every event carries an "id";
//     the last event_history are kept, and {"command": "subscribe", "arguments": {"since": N}} replays
//     those after N before the live stream (the ack says if some are gone);
//   - at most max_connections connections at once, of which at most max_unauthenticated are TCP
//     connections that have not yet sent a valid token (the next gets an error line and is closed);
//     a TCP connection must send a valid token within handshake_timeout_s, and one wrong token closes
//     it; a connection silent for idle_timeout_s (and not subscribed) is closed;
//   - each connection is read no faster than max_requests_per_s (a token bucket of that depth): a request
//     over the rate waits for its turn, and the client, unread meanwhile, blocks (paced, not refused);
//     a client that does not read its replies stops being read once max_queued_bytes are waiting;
//   - the accept loop re-arms after any error (e.g. out of file descriptors), and a connection is
//     forgotten as soon as it closes.
#pragma once

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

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
    std::string token;  // TCP only
    size_t max_line_bytes = 65536;
    int max_connections = 32;           // open connections (both listeners together)
    double idle_timeout_s = 600;        // a connection silent this long (not subscribed) is closed
    double housekeeping_s = 0.25;       // how often idle, unauthenticated and lagging connections are looked for
    size_t max_queued_bytes = 4 << 20;  // per connection: bytes not yet written (events: drop; replies: stop reading)
    int max_unauthenticated = 4;        // TCP connections that have not yet sent a valid token
    double handshake_timeout_s = 5;     // TCP: a valid token within this, or the connection is closed
    double max_requests_per_s = 20;     // per connection (burst of the same size); faster ones are paced; 0 = no limit
    int read_threads = 4;               // workers for read commands
    int rig_threads = 2;                // workers for rig commands (they queue on the rig themselves)
    size_t event_history = 10000;       // events kept for `subscribe since`
  };
  ControlServer(Options options, CommandRegistry* registry);
  ~ControlServer();

  Status Start();
  // Stops accepting, closes every connection, joins their threads.
  void Stop();
  // Stamps `event` with the next "id" and queues it as one line for every subscriber (drops subscribers
  // that cannot keep up). Never waits for a socket. Returns the id.
  int64_t Publish(nlohmann::json event);
  size_t subscribers() const;
  size_t connections() const;  // open connections
  // Requests held back for the per-connection rate, and connections refused at a limit, so far.
  int64_t rate_limited() const;
  int64_t refused_connections() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Compares without leaking the position of the first difference.
bool ConstantTimeEquals(const std::string& a, const std::string& b);

}  // namespace facerig::rigd
