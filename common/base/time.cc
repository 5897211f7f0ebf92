#include "common/base/time.h"

#include <cerrno>
#include <ctime>

#include <fmt/format.h>

namespace facerig {

MonoNs NowMono() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<MonoNs>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

void SleepUntilMono(MonoNs t) {
  timespec ts{};
  ts.tv_sec = t / kNsPerS;
  ts.tv_nsec = t % kNsPerS;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

void SleepUntilMonoSpin(MonoNs t, MonoNs spin_ns) {
  if (spin_ns > 0 && t - spin_ns > NowMono()) SleepUntilMono(t - spin_ns);
  while (NowMono() < t) {
  }
}

static std::string FormatWall(bool compact) {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  std::tm tm{};
  gmtime_r(&ts.tv_sec, &tm);
  if (compact) {
    return fmt::format("{:04}{:02}{:02}T{:02}{:02}{:02}", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                       tm.tm_hour, tm.tm_min, tm.tm_sec);
  }
  return fmt::format("{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z", tm.tm_year + 1900, tm.tm_mon + 1,
                     tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, ts.tv_nsec / 1000000);
}

std::string WallNowIso8601() { return FormatWall(false); }
std::string WallNowCompact() { return FormatWall(true); }

}  // namespace facerig
