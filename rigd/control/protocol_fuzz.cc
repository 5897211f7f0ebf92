// libFuzzer target for the control-protocol parser (socket-free). Build with
//   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DFACERIG_FUZZ=ON && ninja -C build-fuzz protocol_fuzz
//   build-fuzz/rigd/control/protocol_fuzz -max_total_time=60 rigd/control/fuzz_corpus
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "rigd/control/protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string_view line(reinterpret_cast<const char*>(data), size);
  auto r = facerig::rigd::ParseRequest(line, 65536);
  if (r.ok()) {
    facerig::rigd::CommandRegistry reg;
    (void)reg.Dispatch(*r).ToLine();
  }
  (void)facerig::rigd::ParseResponse(line);
  return 0;
}
