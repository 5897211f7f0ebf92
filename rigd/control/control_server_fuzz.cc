// libFuzzer target for the control server's whole request path (slow, ~300 inputs/s under ASan: every
// request crosses the I/O thread and a worker; protocol_fuzz is the fast one): each input is up to 8
// request lines
// sent to a running ControlServer, over its Unix socket or (first byte odd) its TCP listener with or
// without the token, and every reply is read. That covers parsing, the token check, `subscribe` and its
// `since`, the command kinds and worker pools, argument helpers, reply queueing and the line limit;
// ParseResponse (rigctl's side) gets the raw input too. Build with
//   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DFACERIG_FUZZ=ON && ninja -C build-fuzz control_server_fuzz
//   build-fuzz/rigd/control/control_server_fuzz -max_total_time=60 rigd/control/fuzz_corpus
// (deploy/run-fuzz.sh does both).
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <string_view>

#include "rigd/control/control_server.h"
#include "rigd/control/fuzz_commands.h"
#include "rigd/control/protocol.h"
#include "rigd/control/raw_socket_testing.h"

namespace {
using namespace facerig::rigd;
constexpr size_t kMaxLine = 4096;
constexpr char kToken[] = "fuzz-token-0123456789";

struct Harness {
  CommandRegistry reg;
  std::unique_ptr<ControlServer> server;
  ControlServer::Options opt;
  Harness() {
    RegisterFuzzCommands(reg);
    opt.socket = std::filesystem::temp_directory_path() / ("facerig-fuzz-" + std::to_string(getpid())) / "rigd.sock";
    opt.tcp_enabled = true;
    opt.tcp_port = 20000 + (getpid() % 20000);
    opt.token = kToken;
    opt.max_line_bytes = kMaxLine;
    opt.max_requests_per_s = 0;  // pacing would only slow the fuzzer down
    opt.max_connections = 64;
    opt.max_unauthenticated = 64;
    server = std::make_unique<ControlServer>(opt, &reg);
    if (!server->Start().ok()) std::abort();
  }
  ~Harness() {
    server->Stop();
    std::filesystem::remove_all(opt.socket.parent_path());
  }
  int Connect(bool tcp) const {
    int fd = tcp ? testing::RawTcpConnect(opt.tcp_port) : testing::RawConnect(opt.socket.string());
    if (fd < 0) std::abort();
    return fd;
  }
};

// One reply line; false when the server closed the connection. A server that does not answer within
// 5 s is a hang: abort, so libFuzzer keeps the input.
bool ReadReply(int fd) {
  std::string got;
  char c;
  while (true) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 5000) != 1) std::abort();
    ssize_t n = ::read(fd, &c, 1);
    if (n <= 0) return false;
    if (c == '\n') break;
    got.push_back(c);
  }
  (void)ParseResponse(got);
  return true;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Harness h;
  std::string_view in(reinterpret_cast<const char*>(data), size);
  (void)ParseResponse(in);
  const bool tcp = size > 0 && (data[0] & 1);
  const bool with_token = size > 0 && (data[0] & 2);
  int fd = h.Connect(tcp);
  size_t start = 0;
  for (int lines = 0; lines < 8 && start <= in.size(); ++lines) {
    size_t end = in.find('\n', start);
    if (end == std::string_view::npos) end = in.size();
    std::string line(in.substr(start, end - start));
    start = end + 1;
    if (tcp && with_token) {
      // Give well-formed objects the token, so TCP requests get past the check.
      auto j = nlohmann::json::parse(line, nullptr, false);
      if (j.is_object()) {
        j["token"] = kToken;
        line = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
      }
    }
    line.push_back('\n');
    if (::send(fd, line.data(), line.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(line.size())) break;
    if (!ReadReply(fd)) break;  // closed: over the line limit, or a wrong token
  }
  ::close(fd);
  return 0;
}
