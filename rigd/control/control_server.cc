#include "rigd/control/control_server.h"

#include <fmt/format.h>
#include <sys/stat.h>

#include <utility>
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
// A connection's socket, type-erased enough for Publish and Stop.
struct Conn {
  std::mutex write_mu;
  std::function<bool(const std::string&)> write;  // false on error
  std::function<void()> close;
  std::atomic<bool> subscribed{false};
  std::atomic<bool> done{false};
  std::thread thread;
};
}  // namespace

struct ControlServer::Impl {
  Options opt;
  CommandRegistry* registry;
  asio::io_context io;
  std::unique_ptr<stream_protocol::acceptor> unix_acceptor;
  std::unique_ptr<tcp::acceptor> tcp_acceptor;
  std::thread io_thread;
  mutable std::mutex mu;
  std::list<std::shared_ptr<Conn>> conns;
  bool stopped = false;

  template <typename Socket>
  void Serve(std::shared_ptr<Socket> sock, std::shared_ptr<Conn> conn, bool needs_token) {
    auto log = Logger("rigd.control");
    asio::streambuf buf(opt.max_line_bytes + 1);
    while (true) {
      boost::system::error_code ec;
      size_t n = asio::read_until(*sock, buf, '\n', ec);
      if (ec == asio::error::not_found) {
        conn->write(Response::Error(fmt::format("request over the {} byte limit; closing", opt.max_line_bytes)).ToLine());
        break;
      }
      if (ec) break;  // closed
      std::string line(asio::buffers_begin(buf.data()), asio::buffers_begin(buf.data()) + n - 1);
      buf.consume(n);
      auto req = ParseRequest(line, opt.max_line_bytes);
      Response resp;
      if (!req.ok()) {
        resp = Response::Error(req.error().message);
      } else if (needs_token && !ConstantTimeEquals(req->token, opt.token)) {
        resp = Response::Error("permission denied: missing or wrong token");
        log->warn("TCP request '{}' refused: bad token", req->command);
      } else if (req->command == "subscribe") {
        // The acknowledgement goes out before the first event can: an event published between
        // subscribing and acknowledging would otherwise reach the client in the ack's place.
        if (!conn->write(Response::Ok("subscribed: events follow, one per line").ToLine())) break;
        conn->subscribed = true;
        continue;
      } else {
        resp = registry->Dispatch(*req);
      }
      if (!conn->write(resp.ToLine())) break;
    }
    conn->subscribed = false;
    conn->close();
    conn->done = true;
  }

  template <typename Socket>
  std::shared_ptr<Conn> MakeConn(std::shared_ptr<Socket> sock) {
    auto c = std::make_shared<Conn>();
    std::weak_ptr<Conn> weak = c;
    c->write = [sock, weak](const std::string& line) {
      auto self = weak.lock();
      if (!self) return false;
      std::lock_guard lock(self->write_mu);
      boost::system::error_code ec;
      asio::write(*sock, asio::buffer(line), ec);
      return !ec;
    };
    c->close = [sock] {
      boost::system::error_code ec;
      sock->shutdown(asio::socket_base::shutdown_both, ec);
    };
    return c;
  }

  template <typename Acceptor, typename Socket>
  void Accept(Acceptor* acc, bool needs_token) {
    acc->async_accept([this, acc, needs_token](boost::system::error_code ec, Socket s) {
      if (ec) return;  // acceptor closed
      auto sock = std::make_shared<Socket>(std::move(s));
      auto conn = MakeConn(sock);
      {
        std::lock_guard lock(mu);
        if (stopped) return;
        // Reap finished connections.
        for (auto it = conns.begin(); it != conns.end();) {
          if ((*it)->done) {
            (*it)->thread.join();
            it = conns.erase(it);
          } else {
            ++it;
          }
        }
        conns.push_back(conn);
        conn->thread = std::thread([this, sock, conn, needs_token] { Serve(sock, conn, needs_token); });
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
  std::lock_guard lock(impl_->mu);
  for (auto& c : impl_->conns) {
    if (c->subscribed && !c->done && !c->write(line)) c->subscribed = false;
  }
}

size_t ControlServer::subscribers() const {
  std::lock_guard lock(impl_->mu);
  size_t n = 0;
  for (auto& c : impl_->conns) n += c->subscribed ? 1 : 0;
  return n;
}

}  // namespace facerig::rigd
