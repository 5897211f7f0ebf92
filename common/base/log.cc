#include "common/base/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>

#include <cstdlib>
#include <mutex>

namespace facerig {
namespace {

std::mutex& LogMutex() {
  static std::mutex m;
  return m;
}

spdlog::level::level_enum& CurrentLevel() {
  static spdlog::level::level_enum level = [] {
    const char* env = std::getenv("FACERIG_LOG_LEVEL");
    if (env == nullptr) return spdlog::level::info;
    auto l = spdlog::level::from_str(env);
    return l;
  }();
  return level;
}

spdlog::sink_ptr SharedSink() {
  static spdlog::sink_ptr sink = [] {
    auto s = std::make_shared<spdlog::sinks::stderr_color_sink_mt>();
    s->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%-5l%$ [%n] %v");
    return s;
  }();
  return sink;
}

}  // namespace

std::shared_ptr<spdlog::logger> Logger(const std::string& module) {
  std::lock_guard lock(LogMutex());
  if (auto existing = spdlog::get(module)) return existing;
  auto logger = std::make_shared<spdlog::logger>(module, SharedSink());
  logger->set_level(CurrentLevel());
  logger->flush_on(spdlog::level::warn);
  spdlog::register_logger(logger);
  return logger;
}

bool SetLogLevel(const std::string& level) {
  auto l = spdlog::level::from_str(level);
  if (l == spdlog::level::off && level != "off") return false;
  std::lock_guard lock(LogMutex());
  CurrentLevel() = l;
  spdlog::set_level(l);
  return true;
}

}  // namespace facerig
