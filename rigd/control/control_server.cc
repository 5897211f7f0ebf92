#include "rigd/control/control_server.h"

#include <fmt/format.h>
#include <sys/stat.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <utility>
#include <vector>
#include <boost/asio.hpp>

#include "common/base/log.h"

namespace facerig::rigd {
namespace asio = boost::asio;
using asio::ip::tcp;
using asio::local::stream_protocol;

bool ConstantTimeEquals(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  size_t n = std::max(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) {
    unsigned char x = i < a.size() ? a[i] : 0, y = i < b.size() ? b[i] : 0;
    diff |= x ^ y;
  }
  return diff == 0;
}

namespace {
// A connection: its socket (type-erased for Publish and Stop), the queue of events for a subscriber and
// the writer thread that drains it.
struct Conn {
  std::mutex write_mu;                            // one writer on the socket at a time
  std::function<bool(const std::string&)> write;  // blocking write; false on error
  std::function<void()> close;                    // shuts the socket down (unblocks reads and writes)
  std::atomic<bool> subscribed{false};
  std::atomic<bool> done{false};
  std::atomic<int64_t> last_active_ns{0};
  std::thread thread;
  // Events for a subscriber.
  std::mutex q_mu;
  std::condition_variable q_cv;
  std::deque<std::string> queue;
  size_t queued_bytes = 0;
  bool closing = false;
  int64_t lagged_at_ns = 0;  // the subscriber fell behind: only the final `lagged` event is left to write
  std::thread writer;
};

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// At most one line per second per kind of message; the suppressed count goes into the next one.
class RateLimitedLog {
 public:
  template <typename... Args>
  void Warn(fmt::format_string<Args...> f, Args&&... args) {
    int64_t now = SteadyNowNs();
    std::lock_guard lock(mu_);
    if (now - last_ns_ < 1'000'000'000) {
      ++suppressed_;
      return;
    }
    std::string msg = fmt::format(f, std::forward<Args>(args)...);
    if (suppressed_) msg += fmt::format(" ({} more like it suppressed)", suppressed_);
    Logger("rigd.control")->warn("{}", msg);
    last_ns_ = now;
    suppressed_ = 0;
  }

 private:
  std::mutex mu_;
  int64_t last_ns_ = 0;
  int suppressed_ = 0;
};
}  // namespace

struct ControlServer::Impl {
  Options opt;
  CommandRegistry* registry;
  asio::io_context io;
  std::unique_ptr<stream_protocol::acceptor> unix_acceptor;
  std::unique_ptr<tcp::acceptor> tcp_acceptor;
  std::unique_ptr<asio::steady_timer> housekeeping;
  std::thread io_thread;
  mutable std::mutex mu;
  std::list<std::shared_ptr<Conn>> conns;
  bool stopped = false;
  RateLimitedLog refused_log, accept_log, full_log;

  static void StartWriter(const std::shared_ptr<Conn>& conn) {
    conn->writer = std::thread([conn] {
      std::unique_lock lock(conn->q_mu);
      while (true) {
        conn->q_cv.wait(lock, [&] { return conn->closing || !conn->queue.empty(); });
        if (conn->closing) return;
        std::string line = std::move(conn->queue.front());
        conn->queue.pop_front();
        conn->queued_bytes -= line.size();
        lock.unlock();
        bool ok = conn->write(line);
        lock.lock();
        if (!ok || (conn->lagged_at_ns && conn->queue.empty())) {
          // A write failed, or the final `lagged` event is out: the subscription ends here.
          conn->subscribed = false;
          conn->close();
          return;
        }
      }
    });
  }

  static void StopWriter(const std::shared_ptr<Conn>& conn) {
    {
      std::lock_guard lock(conn->q_mu);
      conn->closing = true;
    }
    conn->q_cv.notify_all();
    if (conn->writer.joinable()) conn->writer.join();
  }

  // One request line: never throws.
  Response Handle(const std::string& line, bool needs_token, const std::shared_ptr<Conn>& conn, bool* subscribe) {
    auto req = ParseRequest(line, opt.max_line_bytes);
    if (!req.ok()) return Response::Error(req.error().message);
    if (needs_token && !ConstantTimeEquals(req->token, opt.token)) {
      refused_log.Warn("TCP request '{}' refused: bad token", req->command.substr(0, 64));
      return Response::Error("permission denied: missing or wrong token");
    }
    if (req->command == "subscribe") {
      *subscribe = true;
      return Response::Ok("subscribed: events follow, one per line");
    }
    (void)conn;
    return registry->Dispatch(*req);
  }

  template <typename Socket>
  void Serve(std::shared_ptr<Socket> sock, std::shared_ptr<Conn> conn, bool needs_token) {
    try {
      asio::streambuf buf(opt.max_line_bytes + 1);
      while (true) {
        boost::system::error_code ec;
        size_t n = asio::read_until(*sock, buf, '\n', ec);
        if (ec == asio::error::not_found) {
          conn->write(Response::Error(fmt::format("request over the {} byte limit; closing", opt.max_line_bytes)).ToLine());
          break;
        }
        if (ec) break;  // closed (or shut down by Stop, the idle check or a full queue)
        conn->last_active_ns = SteadyNowNs();
        std::string line(asio::buffers_begin(buf.data()), asio::buffers_begin(buf.data()) + n - 1);
        buf.consume(n);
        bool subscribe = false;
        Response resp;
        try {
          resp = Handle(line, needs_token, conn, &subscribe);
        } catch (const std::exception& e) {
          resp = Response::Error(fmt::format("internal error: {}", e.what()));
        } catch (...) {
          resp = Response::Error("internal error");
        }
        // The acknowledgement goes out before the first event can: an event published between
        // subscribing and acknowledging would otherwise reach the client in the ack's place.
        if (!conn->write(resp.ToLine())) break;
        if (subscribe && !conn->subscribed) {
          StartWriter(conn);
          conn->subscribed = true;
        }
      }
    } catch (const std::exception& e) {
      Logger("rigd.control")->error("connection ended by an error: {}", e.what());
    } catch (...) {
      Logger("rigd.control")->error("connection ended by an unknown error");
    }
    conn->subscribed = false;
    conn->close();
    StopWriter(conn);
    conn->done = true;
  }

  template <typename Socket>
  std::shared_ptr<Conn> MakeConn(std::shared_ptr<Socket> sock) {
    auto c = std::make_shared<Conn>();
    Conn* raw = c.get();  // the socket's functions live in (and die with) the Conn
    c->write = [sock, raw](const std::string& line) {
      std::lock_guard lock(raw->write_mu);
      boost::system::error_code ec;
      asio::write(*sock, asio::buffer(line), ec);
      return !ec;
    };
    c->close = [sock] {
      boost::system::error_code ec;
      sock->shutdown(asio::socket_base::shutdown_both, ec);
    };
    c->last_active_ns = SteadyNowNs();
    return c;
  }

  // Joins finished connections; closes idle ones. mu held.
  void ReapLocked() {
    const int64_t now = SteadyNowNs();
    const auto idle = static_cast<int64_t>(opt.idle_timeout_s * 1e9);
    for (auto it = conns.begin(); it != conns.end();) {
      Conn& c = **it;
      if (c.done) {
        if (c.thread.joinable()) c.thread.join();
        it = conns.erase(it);
        continue;
      }
      if (!c.subscribed && now - c.last_active_ns > idle) c.close();
      {
        // A lagging subscriber that does not read even its final event within 5 s is cut off.
        std::lock_guard q(c.q_mu);
        if (c.lagged_at_ns && now - c.lagged_at_ns > 5'000'000'000LL) c.close();
      }
      ++it;
    }
  }

  void Housekeeping() {
    housekeeping->expires_after(std::chrono::seconds(1));
    housekeeping->async_wait([this](boost::system::error_code ec) {
      if (ec) return;
      {
        std::lock_guard lock(mu);
        if (stopped) return;
        ReapLocked();
      }
      Housekeeping();
    });
  }

  template <typename Acceptor, typename Socket>
  void Accept(Acceptor* acc, bool needs_token) {
    acc->async_accept([this, acc, needs_token](boost::system::error_code ec, Socket s) {
      if (ec == asio::error::operation_aborted) return;  // acceptor closed
      if (ec) {
        // Out of file descriptors (or another transient error): try again shortly; the housekeeping
        // timer reaps finished connections meanwhile.
        accept_log.Warn("accept failed: {}; retrying", ec.message());
        auto t = std::make_shared<asio::steady_timer>(io, std::chrono::milliseconds(100));
        t->async_wait([this, acc, needs_token, t](boost::system::error_code) {
          std::lock_guard lock(mu);
          if (!stopped) Accept<Acceptor, Socket>(acc, needs_token);
        });
        return;
      }
      auto sock = std::make_shared<Socket>(std::move(s));
      {
        std::lock_guard lock(mu);
        if (stopped) return;
        ReapLocked();
        if (static_cast<int>(conns.size()) >= opt.max_connections) {
          full_log.Warn("connection refused: {} connections open (control.max_connections)", conns.size());
          boost::system::error_code wec;
          asio::write(*sock,
                      asio::buffer(Response::Error(fmt::format("busy: {} connections open, the limit; try again later",
                                                               conns.size()))
                                       .ToLine()),
                      wec);
          sock->close(wec);
        } else {
          auto conn = MakeConn(sock);
          conns.push_back(conn);
          conn->thread = std::thread([this, sock, conn, needs_token] { Serve(sock, conn, needs_token); });
        }
      }
      Accept<Acceptor, Socket>(acc, needs_token);
    });
  }
};

ControlServer::ControlServer(Options options, CommandRegistry* registry) : impl_(std::make_unique<Impl>()) {
  impl_->opt = std::move(options);
  impl_->registry = registry;
}

ControlServer::~ControlServer() { Stop(); }

Status ControlServer::Start() {
  Impl& s = *impl_;
  std::error_code fec;
  std::filesystem::create_directories(s.opt.socket.parent_path(), fec);
  // A stale socket from a killed daemon would make bind fail; a live one means another rigd.
  if (std::filesystem::exists(s.opt.socket)) {
    boost::system::error_code ec;
    stream_protocol::socket probe(s.io);
    probe.connect(stream_protocol::endpoint(s.opt.socket.string()), ec);
    if (!ec) {
      return MakeError(ErrorCode::kAlreadyExists, fmt::format("another rigd is listening on {}", s.opt.socket.string()));
    }
    std::filesystem::remove(s.opt.socket, fec);
  }
  try {
    mode_t old = umask(0777 & ~s.opt.socket_mode);
    s.unix_acceptor = std::make_unique<stream_protocol::acceptor>(s.io, stream_protocol::endpoint(s.opt.socket.string()));
    umask(old);
    if (chmod(s.opt.socket.c_str(), static_cast<mode_t>(s.opt.socket_mode)) != 0) {
      return MakeError(ErrorCode::kIo, fmt::format("chmod {}: {}", s.opt.socket.string(), std::strerror(errno)));
    }
    s.Accept<stream_protocol::acceptor, stream_protocol::socket>(s.unix_acceptor.get(), false);
    if (s.opt.tcp_enabled) {
      if (s.opt.token.size() < 16) return MakeError(ErrorCode::kInvalidArgument, "TCP control needs a token of >= 16 characters");
      s.tcp_acceptor = std::make_unique<tcp::acceptor>(
          s.io, tcp::endpoint(asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(s.opt.tcp_port)));
      s.Accept<tcp::acceptor, tcp::socket>(s.tcp_acceptor.get(), true);
    }
  } catch (const boost::system::system_error& e) {
    return MakeError(ErrorCode::kIo, fmt::format("control socket: {}", e.what()));
  }
  s.housekeeping = std::make_unique<asio::steady_timer>(s.io);
  s.Housekeeping();
  s.io_thread = std::thread([&s] { s.io.run(); });
  Logger("rigd.control")->info("listening on {} (mode {:o}){}", s.opt.socket.string(), s.opt.socket_mode,
                               s.opt.tcp_enabled ? fmt::format(" and 127.0.0.1:{} (token)", s.opt.tcp_port) : "");
  return OkStatus();
}

void ControlServer::Stop() {
  Impl& s = *impl_;
  std::list<std::shared_ptr<Conn>> conns;
  {
    std::lock_guard lock(s.mu);
    if (s.stopped) return;
    s.stopped = true;
    conns = s.conns;
  }
  asio::post(s.io, [&s] {
    boost::system::error_code ec;
    if (s.unix_acceptor) s.unix_acceptor->close(ec);
    if (s.tcp_acceptor) s.tcp_acceptor->close(ec);
    if (s.housekeeping) s.housekeeping->cancel();
  });
  if (s.io_thread.joinable()) s.io_thread.join();
  for (auto& c : conns) c->close();
  for (auto& c : conns) {
    if (c->thread.joinable()) c->thread.join();
  }
  std::error_code ec;
  std::filesystem::remove(s.opt.socket, ec);
}

void ControlServer::Publish(const nlohmann::json& event) {
  std::string line = event.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  std::vector<std::shared_ptr<Conn>> subs;
  {
    std::lock_guard lock(impl_->mu);
    for (auto& c : impl_->conns) {
      if (c->subscribed && !c->done) subs.push_back(c);
    }
  }
  // Only queues: a subscriber's socket is written by its own writer thread.
  for (auto& c : subs) {
    std::unique_lock lock(c->q_mu);
    if (c->closing || c->lagged_at_ns) continue;
    if (c->queued_bytes + line.size() > impl_->opt.max_queued_bytes) {
      // It fell behind: what it has not read is dropped, it gets one last event saying so, and the
      // subscription ends (the client can read what it missed with `events`).
      const size_t unread = c->queue.size();
      c->queue.clear();
      c->queue.push_back(nlohmann::json{{"event", "lagged"}, {"dropped_events", unread + 1},
                                        {"text", "this subscriber fell behind; subscription ended (see events)"}}
                             .dump() +
                         "\n");
      c->queued_bytes = c->queue.back().size();
      c->lagged_at_ns = SteadyNowNs();
      c->subscribed = false;
      lock.unlock();
      c->q_cv.notify_one();
      impl_->full_log.Warn("subscriber dropped: {} events unread (control.max_queued_mb)", unread);
      continue;
    }
    c->queued_bytes += line.size();
    c->queue.push_back(line);
    lock.unlock();
    c->q_cv.notify_one();
  }
}

size_t ControlServer::connections() const {
  std::lock_guard lock(impl_->mu);
  size_t n = 0;
  for (auto& c : impl_->conns) n += c->done ? 0 : 1;
  return n;
}

size_t ControlServer::subscribers() const {
  std::lock_guard lock(impl_->mu);
  size_t n = 0;
  for (auto& c : impl_->conns) n += c->subscribed ? 1 : 0;
  return n;
}

}  // namespace facerig::rigd
