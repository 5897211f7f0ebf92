// libFuzzer target for the control protocol without sockets (fast: the >= 1 M executions run): the
// request parser, dispatch through a registry of argument-reading commands, the reply line, and
// ParseResponse (rigctl's side). control_server_fuzz sends the same inputs through a running server.
// Build with
//   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DFACERIG_FUZZ=ON && ninja -C build-fuzz protocol_fuzz
//   build-fuzz/rigd/control/protocol_fuzz -max_total_time=60 rigd/control/fuzz_corpus
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "rigd/control/fuzz_commands.h"
#include "rigd/control/protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static facerig::rigd::CommandRegistry* reg = [] {
    auto* r = new facerig::rigd::CommandRegistry;
    facerig::rigd::RegisterFuzzCommands(*r);
    return r;
  }();
  std::string_view in(reinterpret_cast<const char*>(data), size);
  // Every line of the input, as the server splits them.
  for (size_t start = 0; start <= in.size();) {
    size_t end = in.find('\n', start);
    if (end == std::string_view::npos) end = in.size();
    auto r = facerig::rigd::ParseRequest(in.substr(start, end - start), 65536);
    if (r.ok()) (void)reg->Dispatch(*r).ToLine();
    start = end + 1;
  }
  (void)facerig::rigd::ParseResponse(in);
  return 0;
}
