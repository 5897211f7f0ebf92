#include "rigd/control/control_server.h"

#include <fmt/format.h>
#include <sys/stat.h>

#include <boost/asio.hpp>
#include <boost/asio/thread_pool.hpp>
#include <chrono>
#include <deque>
#include <utility>
#include <vector>

#include "common/base/log.h"
#include "common/base/time.h"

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

// At most one line per second per kind of message; the suppressed count goes into the next one.
class RateLimitedLog {
 public:
  template <typename... Args>
  void Warn(fmt::format_string<Args...> f, Args&&... args) {
    int64_t now = NowMono();
    std::lock_guard lock(mu_);
    if (now - last_ns_ < kNsPerS) {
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

// One line waiting to be written: a reply (event_id 0) or an event, shared by every subscriber.
struct OutLine {
  std::shared_ptr<const std::string> text;
  int64_t event_id = 0;
};

// What the server sees of a connection, whatever its socket. Fields under `mu` are touched by Publish
// (any thread) and the I/O thread; the rest by the I/O thread only.
struct Conn : std::enable_shared_from_this<Conn> {
  virtual ~Conn() = default;
  virtual void Close() = 0;                                  // I/O thread
  virtual void KickWrite() = 0;                              // any thread: starts the writer unless it runs
  virtual void Read() = 0;                                   // I/O thread: reads the next request line
  virtual void Defer(std::string line, double seconds) = 0;  // I/O thread: handles `line` later

  std::mutex mu;
  std::deque<OutLine> out;  // front = being written
  size_t out_bytes = 0;
  bool writing = false;
  bool subscribed = false;
  bool lagged = false;
  int64_t lagged_at_ns = 0;
  int64_t written_event_id = 0;  // the last event fully written
  int64_t replay_next = 0;       // > 0: catching up from the history, this id next (live events wait)

  // I/O thread only.
  bool tcp = false;
  bool authenticated = false;  // Unix connections are; TCP ones after their first valid token
  bool closed = false;
  bool in_flight = false;    // a request is with a worker
  bool read_paused = false;  // the client does not read its replies
  bool close_after_write = false;
  int64_t accepted_ns = 0;
  int64_t last_active_ns = 0;
  double tokens = 0;  // rate limit bucket
  int64_t tokens_at_ns = 0;
};
}  // namespace

struct ControlServer::Impl {
  Options opt;
  CommandRegistry* registry;
  asio::io_context io;
  std::unique_ptr<asio::thread_pool> read_pool, rig_pool;
  std::unique_ptr<stream_protocol::acceptor> unix_acceptor;
  std::unique_ptr<tcp::acceptor> tcp_acceptor;
  std::unique_ptr<asio::steady_timer> housekeeping;
  std::unique_ptr<asio::steady_timer> accept_retry[2];  // per listener (Unix, TCP): a retry after an error
  std::thread io_thread;
  mutable std::mutex mu;  // conns, stopped
  std::vector<std::shared_ptr<Conn>> conns;
  bool stopped = false;
  // Events: ids and the history for `subscribe since`; Publish delivers under publish_mu so that every
  // subscriber sees ids in order.
  mutable std::mutex publish_mu;
  int64_t next_event_id = 1;
  std::deque<std::pair<int64_t, std::shared_ptr<const std::string>>> history;
  std::atomic<int64_t> rate_limited{0}, refused_connections{0};
  RateLimitedLog refused_log, accept_log, full_log, rate_log;

  // Queues a line on `c`; mu of c held. Events past the queue bound turn the subscriber lagged.
  void QueueLocked(Conn& c, OutLine line) {
    c.out_bytes += line.text->size();
    c.out.push_back(std::move(line));
    if (!c.writing) {
      c.writing = true;
      c.KickWrite();
    }
  }

  void DeliverLocked(Conn& c, const OutLine& ev) {
    if (!c.subscribed || c.replay_next) return;  // a catching-up subscriber reads it from the history
    if (c.out_bytes + ev.text->size() <= opt.max_queued_bytes) {
      QueueLocked(c, ev);
      return;
    }
    LagLocked(c, 1);
  }

  // It fell behind: what it has not read is dropped (all but the line being written), it gets one last
  // event saying so and where to resume, and the subscription ends. mu of c held.
  void LagLocked(Conn& c, size_t dropped) {
    int64_t resume_id = c.replay_next ? c.replay_next - 1 : c.written_event_id;
    while (c.out.size() > (c.writing ? 1u : 0u)) {
      dropped += c.out.back().event_id ? 1 : 0;
      c.out_bytes -= c.out.back().text->size();
      c.out.pop_back();
    }
    if (!c.out.empty() && c.out.front().event_id) resume_id = c.out.front().event_id;
    QueueLocked(c, {std::make_shared<const std::string>(
                        nlohmann::json{{"event", "lagged"},
                                       {"dropped_events", dropped},
                                       {"resume_id", resume_id},
                                       {"text", fmt::format("this subscriber fell behind; subscription ended "
                                                            "(subscribe with since={} to resume)",
                                                            resume_id)}}
                            .dump() +
                        "\n"),
                    0});
    c.lagged = true;
    c.lagged_at_ns = NowMono();
    c.subscribed = false;
    c.replay_next = 0;
    full_log.Warn("subscriber dropped: {} events unread (control.max_queued_mb)", dropped);
  }

  // A catching-up subscriber's next events from the history, up to half its queue bound; live from the
  // moment it has caught up. publish_mu and mu of c held.
  void RefillLocked(Conn& c) {
    while (c.replay_next && c.out_bytes < opt.max_queued_bytes / 2) {
      if (c.replay_next >= next_event_id) {
        c.replay_next = 0;  // caught up
        return;
      }
      const int64_t oldest = history.front().first;  // ids in the history are consecutive
      if (c.replay_next < oldest) {                  // trimmed under it while it read slowly
        LagLocked(c, static_cast<size_t>(oldest - c.replay_next));
        return;
      }
      const auto& [id, line] = history[static_cast<size_t>(c.replay_next - oldest)];
      QueueLocked(c, {line, id});
      ++c.replay_next;
    }
  }

  // `subscribe` (I/O thread): the ack, then the history after `since`, then live events, in order.
  void Subscribe(Conn& c, const nlohmann::json& args) {
    int64_t since = -1;
    if (args.contains("since")) {
      if (!args["since"].is_number_integer() || args["since"].get<int64_t>() < 0) {
        std::lock_guard lock(c.mu);
        QueueLocked(c, {std::make_shared<const std::string>(
                           Response::Error("argument 'since' must be an event id (an integer >= 0)").ToLine())});
        return;
      }
      since = args["since"].get<int64_t>();
    }
    std::lock_guard plock(publish_mu);
    std::lock_guard lock(c.mu);
    if (c.lagged) return;  // its connection ends once the `lagged` event is out
    const int64_t oldest = history.empty() ? next_event_id : history.front().first;
    nlohmann::json a = {{"next_id", next_event_id}, {"oldest_id", oldest}};
    std::string text = "subscribed: events follow, one per line";
    if (since >= 0) {
      const int64_t missed = std::max<int64_t>(0, oldest - since - 1);
      a["missed"] = missed;
      text = missed ? fmt::format(
                          "subscribed from event {}; events {}..{} are gone (control.event_history), "
                          "see the `events` command",
                          oldest, since + 1, oldest - 1)
                    : fmt::format("subscribed from event {}", since + 1);
    }
    QueueLocked(c, {std::make_shared<const std::string>(Response::Ok(text, a).ToLine())});
    c.subscribed = true;
    if (since >= 0) {
      c.replay_next = std::max(since + 1, oldest);
      RefillLocked(c);
    }
  }

  // Seconds until the connection may send its next request (0: now, and a token is taken).
  double PaceDelay(Conn& c) {
    if (opt.max_requests_per_s <= 0) return 0;
    const int64_t now = NowMono();
    const double burst = std::max(1.0, opt.max_requests_per_s);
    c.tokens = std::min(burst, c.tokens + static_cast<double>(now - c.tokens_at_ns) * 1e-9 * opt.max_requests_per_s);
    c.tokens_at_ns = now;
    if (c.tokens >= 1) {
      c.tokens -= 1;
      return 0;
    }
    ++rate_limited;
    rate_log.Warn("a client is over {:g} requests/s (control.max_requests_per_s): its requests wait their turn",
                  opt.max_requests_per_s);
    return (1 - c.tokens) / opt.max_requests_per_s;
  }

  // One request line, on the I/O thread. Returns true when it continues elsewhere (a worker, or the
  // pacing timer), which then resumes reading.
  bool OnLine(const std::shared_ptr<Conn>& cp, const std::string& line) {
    Conn& c = *cp;
    auto reply = [&](const Response& r) {
      std::lock_guard lock(c.mu);
      QueueLocked(c, {std::make_shared<const std::string>(r.ToLine())});
    };
    if (double wait = PaceDelay(c); wait > 0) {
      // Over the rate: this request waits for its turn, and nothing more is read from this client
      // meanwhile (its socket fills up and it blocks): paced, not refused.
      c.Defer(line, wait);
      return true;
    }
    auto req = ParseRequest(line, opt.max_line_bytes);
    if (!req.ok()) {
      reply(Response::Error(req.error().message));
      return false;
    }
    if (c.tcp) {
      if (!ConstantTimeEquals(req->token, opt.token)) {
        refused_log.Warn("TCP request '{}' refused: bad token; connection closed", req->command.substr(0, 64));
        reply(Response::Error("permission denied: missing or wrong token; connection closed"));
        c.close_after_write = true;
        return false;
      }
      c.authenticated = true;
    }
    if (req->command == "subscribe") {
      Subscribe(c, req->arguments);
      return false;
    }
    asio::thread_pool& pool = registry->Kind(req->command) == CommandKind::kRig ? *rig_pool : *read_pool;
    c.in_flight = true;
    asio::post(pool, [this, cp, r = std::move(req).value()] {
      Response resp;
      try {
        resp = registry->Dispatch(r);
      } catch (const std::exception& e) {
        resp = Response::Error(fmt::format("internal error: {}", e.what()));
      } catch (...) {
        resp = Response::Error("internal error");
      }
      auto text = std::make_shared<const std::string>(resp.ToLine());
      asio::post(io, [this, cp, text] {
        cp->in_flight = false;
        if (cp->closed) return;
        cp->last_active_ns = NowMono();
        {
          std::lock_guard lock(cp->mu);
          QueueLocked(*cp, {text});
        }
        ContinueReading(cp);
      });
    });
    return true;
  }

  void ContinueReading(const std::shared_ptr<Conn>& c);

  void Forget(const std::shared_ptr<Conn>& c) {
    std::lock_guard lock(mu);
    std::erase(conns, c);
  }

  // Closes idle, slow-to-authenticate and lagging connections (I/O thread, every 250 ms).
  void Housekeep() {
    const int64_t now = NowMono();
    const auto idle = static_cast<int64_t>(opt.idle_timeout_s * 1e9);
    const auto handshake = static_cast<int64_t>(opt.handshake_timeout_s * 1e9);
    std::vector<std::shared_ptr<Conn>> all;
    {
      std::lock_guard lock(mu);
      all = conns;
    }
    for (auto& c : all) {
      bool subscribed, lag_expired;
      {
        std::lock_guard lock(c->mu);
        subscribed = c->subscribed;
        lag_expired = c->lagged && now - c->lagged_at_ns > 5 * kNsPerS;
      }
      if (lag_expired)
        c->Close();
      else if (c->tcp && !c->authenticated && now - c->accepted_ns > handshake)
        c->Close();
      else if (!subscribed && !c->in_flight && now - c->last_active_ns > idle)
        c->Close();
    }
  }

  void ArmHousekeeping() {
    housekeeping->expires_after(std::chrono::duration_cast<std::chrono::nanoseconds>(
        std::chrono::duration<double>(std::max(1e-4, opt.housekeeping_s))));
    housekeeping->async_wait([this](boost::system::error_code ec) {
      if (ec) return;
      {
        // A round already due when Stop cancelled the timer still runs (asio cannot cancel it): it
        // must not arm the next, or io.run never returns and Stop's join waits for ever.
        std::lock_guard lock(mu);
        if (stopped) return;
      }
      Housekeep();
      ArmHousekeeping();
    });
  }

  template <typename Socket>
  struct Session;

  template <typename Acceptor, typename Socket>
  void Accept(Acceptor* acc, bool is_tcp);
};

template <typename Socket>
struct ControlServer::Impl::Session final : Conn {
  Session(Impl* server, Socket s)
      : srv(server), sock(std::move(s)), pace(sock.get_executor()), buf(server->opt.max_line_bytes + 1) {}
  Impl* srv;
  Socket sock;
  asio::steady_timer pace;  // a request over the rate waits on it
  asio::streambuf buf;

  // A request line: handled, then the next one read unless a worker or the pacing timer has it.
  void Handle(const std::string& line) {
    bool taken = false;
    try {
      taken = srv->OnLine(shared_from_this(), line);
    } catch (const std::exception& e) {
      Logger("rigd.control")->error("request ended by an error: {}", e.what());
      std::lock_guard lock(mu);
      srv->QueueLocked(
          *this,
          {std::make_shared<const std::string>(Response::Error(fmt::format("internal error: {}", e.what())).ToLine())});
    }
    if (!taken && !close_after_write) srv->ContinueReading(shared_from_this());
  }

  void Defer(std::string line, double seconds) override {
    in_flight = true;  // not idle: it is waiting for its turn
    pace.expires_after(std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(seconds)));
    pace.async_wait([s = self(), line = std::move(line)](boost::system::error_code ec) {
      s->in_flight = false;
      if (ec || s->closed) return;
      s->Handle(line);
    });
  }

  std::shared_ptr<Session> self() { return std::static_pointer_cast<Session>(shared_from_this()); }

  void Close() override {
    if (closed) return;
    closed = true;
    pace.cancel();
    boost::system::error_code ec;
    sock.shutdown(asio::socket_base::shutdown_both, ec);
    sock.close(ec);
    {
      std::lock_guard lock(mu);
      subscribed = false;
    }
    srv->Forget(shared_from_this());
  }

  void KickWrite() override {
    asio::post(srv->io, [s = self()] { s->WriteNext(); });
  }

  void WriteNext() {
    std::shared_ptr<const std::string> text;
    bool close_now = false;
    {
      std::lock_guard lock(mu);
      if (closed) {
        writing = false;
        return;
      }
      if (out.empty()) {
        writing = false;
        close_now = close_after_write;
      } else {
        text = out.front().text;
      }
    }
    if (close_now) Close();
    if (!text) return;
    asio::async_write(sock, asio::buffer(*text), [s = self(), text](boost::system::error_code ec, size_t) {
      bool end = false, replaying = false;
      size_t waiting = 0;
      {
        std::lock_guard lock(s->mu);
        if (!s->out.empty()) {
          if (s->out.front().event_id) s->written_event_id = s->out.front().event_id;
          s->out_bytes -= s->out.front().text->size();
          s->out.pop_front();
        }
        // A failed write, or the final `lagged` event is out: the connection ends here.
        end = ec || (s->lagged && s->out.empty());
        replaying = s->replay_next != 0;
        waiting = s->out_bytes;
      }
      if (end) {
        s->Close();
        return;
      }
      if (replaying) {
        std::lock_guard plock(s->srv->publish_mu);
        std::lock_guard lock(s->mu);
        s->srv->RefillLocked(*s);
      }
      if (s->read_paused && waiting < s->srv->opt.max_queued_bytes / 2) {
        s->read_paused = false;
        s->Read();
      }
      s->WriteNext();
    });
  }

  void Read() override {
    if (closed) return;
    asio::async_read_until(sock, buf, '\n', [s = self()](boost::system::error_code ec, size_t n) {
      if (s->closed) return;
      if (ec == asio::error::not_found) {
        std::lock_guard lock(s->mu);
        s->srv->QueueLocked(
            *s, {std::make_shared<const std::string>(
                    Response::Error(fmt::format("request over the {} byte limit; closing", s->srv->opt.max_line_bytes))
                        .ToLine())});
        s->close_after_write = true;
        return;
      }
      if (ec) {  // closed by the client (or by Stop, the housekeeping)
        s->Close();
        return;
      }
      s->last_active_ns = NowMono();
      std::string line(asio::buffers_begin(s->buf.data()), asio::buffers_begin(s->buf.data()) + n - 1);
      s->buf.consume(n);
      s->Handle(line);
    });
  }
};

void ControlServer::Impl::ContinueReading(const std::shared_ptr<Conn>& c) {
  if (c->closed || c->close_after_write) return;
  size_t waiting;
  {
    std::lock_guard lock(c->mu);
    waiting = c->out_bytes;
  }
  if (waiting > opt.max_queued_bytes) {
    c->read_paused = true;  // the writer resumes reading once the client has read its replies
    return;
  }
  c->Read();
}

template <typename Acceptor, typename Socket>
void ControlServer::Impl::Accept(Acceptor* acc, bool is_tcp) {
  acc->async_accept([this, acc, is_tcp](boost::system::error_code ec, Socket s) {
    if (ec == asio::error::operation_aborted) return;  // acceptor closed
    if (ec) {
      // Out of file descriptors (or another transient error): try again shortly.
      accept_log.Warn("accept failed: {}; retrying", ec.message());
      asio::steady_timer& t = *accept_retry[is_tcp ? 1 : 0];
      t.expires_after(std::chrono::milliseconds(100));
      t.async_wait([this, acc, is_tcp](boost::system::error_code wec) {
        if (wec) return;  // cancelled by Stop
        std::lock_guard lock(mu);
        if (!stopped) Accept<Acceptor, Socket>(acc, is_tcp);
      });
      return;
    }
    std::string refuse;
    {
      std::lock_guard lock(mu);
      if (stopped) return;
      int unauthenticated = 0;
      for (const auto& c : conns) unauthenticated += c->tcp && !c->authenticated;
      if (static_cast<int>(conns.size()) >= opt.max_connections) {
        full_log.Warn("connection refused: {} connections open (control.max_connections)", conns.size());
        refuse = fmt::format("busy: {} connections open, the limit; try again later", conns.size());
      } else if (is_tcp && unauthenticated >= opt.max_unauthenticated) {
        full_log.Warn(
            "TCP connection refused: {} connections have not sent their token yet "
            "(control.tcp.max_unauthenticated)",
            unauthenticated);
        refuse = fmt::format("busy: {} TCP connections are not yet authenticated; try again later", unauthenticated);
      } else {
        auto conn = std::make_shared<Session<Socket>>(this, std::move(s));
        conn->tcp = is_tcp;
        conn->authenticated = !is_tcp;
        conn->accepted_ns = conn->last_active_ns = conn->tokens_at_ns = NowMono();
        conn->tokens = std::max(1.0, opt.max_requests_per_s);
        conns.push_back(conn);
        conn->Read();
      }
    }
    if (!refuse.empty()) {
      ++refused_connections;
      // A fresh socket's send buffer is empty: this short write cannot block.
      boost::system::error_code wec;
      asio::write(s, asio::buffer(Response::Error(refuse).ToLine()), wec);
      s.close(wec);
    }
    Accept<Acceptor, Socket>(acc, is_tcp);
  });
}

ControlServer::ControlServer(Options options, CommandRegistry* registry) : impl_(std::make_unique<Impl>()) {
  impl_->opt = std::move(options);
  impl_->registry = registry;
}

ControlServer::~ControlServer() { Stop(); }
Status ControlServer::Start() {
  Impl& s = *impl_;
  for (auto& t : s.accept_retry) t = std::make_unique<asio::steady_timer>(s.io);
  std::error_code fec;
  std::filesystem::create_directories(s.opt.socket.parent_path(), fec);
  // A stale socket from a killed daemon would make bind fail; a live one means another rigd.
  if (std::filesystem::exists(s.opt.socket)) {
    boost::system::error_code ec;
    stream_protocol::socket probe(s.io);
    probe.connect(stream_protocol::endpoint(s.opt.socket.string()), ec);
    if (!ec) {
      return MakeError(ErrorCode::kAlreadyExists,
                       fmt::format("another rigd is listening on {}", s.opt.socket.string()));
    }
    std::filesystem::remove(s.opt.socket, fec);
  }
  try {
    mode_t old = umask(0777 & ~s.opt.socket_mode);
    s.unix_acceptor =
        std::make_unique<stream_protocol::acceptor>(s.io, stream_protocol::endpoint(s.opt.socket.string()));
    umask(old);
    if (chmod(s.opt.socket.c_str(), static_cast<mode_t>(s.opt.socket_mode)) != 0) {
      return MakeError(ErrorCode::kIo, fmt::format("chmod {}: {}", s.opt.socket.string(), std::strerror(errno)));
    }
    s.Accept<stream_protocol::acceptor, stream_protocol::socket>(s.unix_acceptor.get(), false);
    if (s.opt.tcp_enabled) {
      if (s.opt.token.size() < 16)
        return MakeError(ErrorCode::kInvalidArgument, "TCP control needs a token of >= 16 characters");
      s.tcp_acceptor = std::make_unique<tcp::acceptor>(
          s.io, tcp::endpoint(asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(s.opt.tcp_port)));
      s.Accept<tcp::acceptor, tcp::socket>(s.tcp_acceptor.get(), true);
    }
  } catch (const boost::system::system_error& e) {
    return MakeError(ErrorCode::kIo, fmt::format("control socket: {}", e.what()));
  }
  s.read_pool = std::make_unique<asio::thread_pool>(static_cast<size_t>(std::max(1, s.opt.read_threads)));
  s.rig_pool = std::make_unique<asio::thread_pool>(static_cast<size_t>(std::max(1, s.opt.rig_threads)));
  s.housekeeping = std::make_unique<asio::steady_timer>(s.io);
  s.ArmHousekeeping();
  s.io_thread = std::thread([&s] { s.io.run(); });
  Logger("rigd.control")
      ->info("listening on {} (mode {:o}){}", s.opt.socket.string(), s.opt.socket_mode,
             s.opt.tcp_enabled ? fmt::format(" and 127.0.0.1:{} (token)", s.opt.tcp_port) : "");
  return OkStatus();
}

void ControlServer::Stop() {
  Impl& s = *impl_;
  {
    std::lock_guard lock(s.mu);
    if (s.stopped) return;
    s.stopped = true;
  }
  if (!s.io_thread.joinable()) return;  // never started
  asio::post(s.io, [&s] {
    boost::system::error_code ec;
    if (s.unix_acceptor) s.unix_acceptor->close(ec);
    if (s.tcp_acceptor) s.tcp_acceptor->close(ec);
    if (s.housekeeping) s.housekeeping->cancel();
    for (auto& t : s.accept_retry) t->cancel();
    std::vector<std::shared_ptr<Conn>> all;
    {
      std::lock_guard lock(s.mu);
      all = s.conns;
    }
    for (auto& c : all) c->Close();
  });
  // Handlers already running finish (their replies go nowhere); queued ones are dropped.
  s.read_pool->stop();
  s.rig_pool->stop();
  s.read_pool->join();
  s.rig_pool->join();
  s.io_thread.join();
  std::error_code ec;
  std::filesystem::remove(s.opt.socket, ec);
}

int64_t ControlServer::Publish(nlohmann::json event) {
  Impl& s = *impl_;
  std::lock_guard plock(s.publish_mu);
  const int64_t id = s.next_event_id++;
  event["id"] = id;
  auto line =
      std::make_shared<const std::string>(event.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  s.history.emplace_back(id, line);
  while (s.history.size() > s.opt.event_history) s.history.pop_front();
  std::vector<std::shared_ptr<Conn>> subs;
  {
    std::lock_guard lock(s.mu);
    subs = s.conns;
  }
  // Only queues: sockets are written by the I/O thread.
  for (auto& c : subs) {
    std::lock_guard lock(c->mu);
    s.DeliverLocked(*c, {line, id});
  }
  return id;
}

size_t ControlServer::connections() const {
  std::lock_guard lock(impl_->mu);
  return impl_->conns.size();
}

size_t ControlServer::subscribers() const {
  std::vector<std::shared_ptr<Conn>> all;
  {
    std::lock_guard lock(impl_->mu);
    all = impl_->conns;
  }
  size_t n = 0;
  for (auto& c : all) {
    std::lock_guard lock(c->mu);
    n += c->subscribed ? 1 : 0;
  }
  return n;
}

int64_t ControlServer::rate_limited() const { return impl_->rate_limited; }
int64_t ControlServer::refused_connections() const { return impl_->refused_connections; }

}  // namespace facerig::rigd
