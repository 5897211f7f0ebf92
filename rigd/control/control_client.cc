#include "rigd/control/control_client.h"

#include <fmt/format.h>

#include <utility>
#include <boost/asio.hpp>

namespace facerig::rigd {
namespace asio = boost::asio;

struct ControlClient::Impl {
  asio::io_context io;
  std::unique_ptr<asio::local::stream_protocol::socket> unix_sock;
  std::unique_ptr<asio::ip::tcp::socket> tcp_sock;
  std::string token;
  asio::streambuf buf;

  Status Write(const std::string& line) {
    boost::system::error_code ec;
    if (unix_sock) asio::write(*unix_sock, asio::buffer(line), ec);
    else asio::write(*tcp_sock, asio::buffer(line), ec);
    if (ec) return MakeError(ErrorCode::kUnavailable, fmt::format("rigd connection: {}", ec.message()));
    return OkStatus();
  }
  Result<std::string> ReadLine() {
    boost::system::error_code ec;
    size_t n = unix_sock ? asio::read_until(*unix_sock, buf, '\n', ec) : asio::read_until(*tcp_sock, buf, '\n', ec);
    if (ec) return MakeError(ErrorCode::kUnavailable, fmt::format("rigd closed the connection ({})", ec.message()));
    std::string line(asio::buffers_begin(buf.data()), asio::buffers_begin(buf.data()) + n - 1);
    buf.consume(n);
    return line;
  }
};

ControlClient::ControlClient(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ControlClient::~ControlClient() = default;

Result<std::unique_ptr<ControlClient>> ControlClient::Connect(const std::string& address, const std::string& token) {
  auto impl = std::make_unique<Impl>();
  impl->token = token;
  boost::system::error_code ec;
  if (address.rfind("tcp:", 0) == 0) {
    std::string rest = address.substr(4);
    auto colon = rest.rfind(':');
    if (colon == std::string::npos) return MakeError(ErrorCode::kInvalidArgument, "tcp address is tcp:HOST:PORT");
    impl->tcp_sock = std::make_unique<asio::ip::tcp::socket>(impl->io);
    auto addr = asio::ip::make_address(rest.substr(0, colon), ec);
    if (ec) return MakeError(ErrorCode::kInvalidArgument, "bad host in " + address);
    impl->tcp_sock->connect({addr, static_cast<unsigned short>(std::stoi(rest.substr(colon + 1)))}, ec);
  } else {
    std::string path = address.rfind("unix:", 0) == 0 ? address.substr(5) : address;
    impl->unix_sock = std::make_unique<asio::local::stream_protocol::socket>(impl->io);
    impl->unix_sock->connect(asio::local::stream_protocol::endpoint(path), ec);
  }
  if (ec) {
    return MakeError(ErrorCode::kUnavailable,
                     fmt::format("cannot reach rigd at {}: {} (is it running? are you in its group?)", address, ec.message()));
  }
  return std::unique_ptr<ControlClient>(new ControlClient(std::move(impl)));
}

Result<Response> ControlClient::Call(const std::string& command, const nlohmann::json& arguments) {
  nlohmann::json req = {{"command", command}, {"arguments", arguments.is_null() ? nlohmann::json::object() : arguments}};
  if (!impl_->token.empty()) req["token"] = impl_->token;
  FR_ASSIGN_OR_RETURN(std::string line, RawCall(req.dump()));
  return ParseResponse(line);
}

Result<std::string> ControlClient::RawCall(const std::string& line) {
  FR_RETURN_IF_ERROR(impl_->Write(line + "\n"));
  return impl_->ReadLine();
}

Status ControlClient::Subscribe(const std::function<bool(const nlohmann::json&)>& on_event, int64_t since) {
  nlohmann::json args = nlohmann::json::object();
  if (since >= 0) args["since"] = since;
  FR_ASSIGN_OR_RETURN(Response r, Call("subscribe", args));
  if (r.result != kResultSuccess) return MakeError(ErrorCode::kFailedPrecondition, r.text);
  while (true) {
    FR_ASSIGN_OR_RETURN(std::string line, impl_->ReadLine());
    nlohmann::json ev = nlohmann::json::parse(line, nullptr, false);
    if (ev.is_discarded()) continue;
    if (!on_event(ev)) return OkStatus();
  }
}

}  // namespace facerig::rigd
