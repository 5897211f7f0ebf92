// One named spdlog logger per module ("rigd.trigger", "hw_sim", ...), all writing to one stderr sink
// (systemd's journal picks stderr up). The level comes from FACERIG_LOG_LEVEL (trace..off) or SetLogLevel.
#pragma once

#include <spdlog/spdlog.h>

#include <memory>
#include <string>

namespace facerig {

// The logger of `module`, created on first use. Thread-safe.
std::shared_ptr<spdlog::logger> Logger(const std::string& module);

// Sets the level of every logger, present and future ("info", "debug", ...). Returns false if unknown.
bool SetLogLevel(const std::string& level);

}  // namespace facerig
