#include "common/base/time.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <ctime>

#include <fmt/format.h>

namespace facerig {

MonoNs ThreadRunDelayNs() {
  // "<on-cpu ns> <run-queue wait ns> <timeslices>\n"
  int fd = ::open("/proc/thread-self/schedstat", O_RDONLY | O_CLOEXEC);
  if (fd < 0) return -1;
  char buf[96];
  ssize_t n = ::read(fd, buf, sizeof buf - 1);
  ::close(fd);
  if (n <= 0) return -1;
  buf[n] = 0;
  unsigned long long on_cpu = 0, waited = 0;
  if (std::sscanf(buf, "%llu %llu", &on_cpu, &waited) != 2) return -1;
  return static_cast<MonoNs>(waited);
}

MonoNs OwnTimer::ns() const {
  const MonoNs wall = NowMono() - wall0;
  const MonoNs delay = ThreadRunDelayNs();
  if (delay0 < 0 || delay < delay0) return wall;
  return std::max<MonoNs>(0, wall - (delay - delay0));
}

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
