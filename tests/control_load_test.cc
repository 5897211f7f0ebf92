// rigd's control server under hostile load (issue #17), the real daemon as a process: 20 clients
// hammering read commands and 2 subscribers (one that never reads) during a protocol run of the
// session's 20 expressions, then the connection limit.
//
// Bars, from the issue: every capture fires on time (no late_release at the daemon's default 0.3 ms;
// RUN_SERIAL, so the only load is this test's) and ends with every image verified; `status` p99 latency
// under 50 ms; rigd's RSS bounded; a new client at the connection limit answered within 100 ms.
// The RSS bound is derived from the server's design, not measured: its threads are fixed (one I/O
// thread and the two worker pools), so what clients can add is their queued bytes: at most
// max_queued_bytes (4 MB) per connection for events or unread replies, times max_connections (32),
// plus the request buffers (max_line_bytes, 64 kB, each): 32 x (4 MB + 64 kB) = 130 MB over the
// daemon's RSS before the clients came. Under the old thread-per-connection server 200 idle
// connections added 1.6 GB (8 MB locked stacks).
#include <fmt/format.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <fstream>
#include <iterator>
#include <map>
#include <thread>

#include "rigd/control/raw_socket_testing.h"
#include "tests/daemon_process.h"
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

double RssMb(pid_t pid) {
  std::ifstream f(fmt::format("/proc/{}/status", pid));
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  }
  return -1;
}

using testing::RawConnect;

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return -1;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

TEST(ControlLoad, TwentyReadersAndAStuckSubscriberDuringAProtocolRun) {
  fs::path dir = testing::TestDir("control_load");
  // The daemon's own release bar (the fixture relaxes it for behaviour tests).
  fs::path config = testing::WriteSimConfig(dir, {{"capture", {{"max_release_late_ms", 0.3}}}});
  testing::DaemonProcess daemon(config, dir / "state");
  daemon.Start();
  auto c = daemon.Client();
  ASSERT_EQ(c->Call("subject-add", {{"subject", "S1701"}, {"consent", "research"}})->result, kResultSuccess);
  ASSERT_EQ(c->Call("preflight")->result, kResultSuccess);
  ASSERT_EQ(c->Call("session-start", {{"subject", "S1701"}})->result, kResultSuccess);
  auto session = c->Call("session-status");
  ASSERT_TRUE(session.ok());
  const json expressions = session->arguments["expressions"];
  ASSERT_EQ(expressions.size(), 20u);
  const double rss_before = RssMb(daemon.pid());

  std::atomic<bool> stop{false};
  // 2 subscribers: one reads every event, one never reads anything.
  int stuck = RawConnect(daemon.socket());
  ASSERT_GE(stuck, 0);
  const std::string sub = "{\"command\":\"subscribe\"}\n";
  ASSERT_EQ(::write(stuck, sub.data(), sub.size()), static_cast<ssize_t>(sub.size()));
  std::atomic<int> downloads_seen{0};
  std::thread reader([&] {
    int fd = RawConnect(daemon.socket());
    timeval tv{0, 200000};  // wakes to see `stop`
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    ASSERT_EQ(::write(fd, sub.data(), sub.size()), static_cast<ssize_t>(sub.size()));
    std::string pending;
    char b[65536];
    while (!stop) {
      ssize_t got = ::read(fd, b, sizeof b);
      if (got == 0) break;
      if (got < 0) continue;
      pending.append(b, static_cast<size_t>(got));
      size_t nl;
      while ((nl = pending.find('\n')) != std::string::npos) {
        json ev = json::parse(pending.substr(0, nl), nullptr, false);
        pending.erase(0, nl + 1);
        if (!ev.is_discarded() && ev.value("event", "") == "download") ++downloads_seen;
      }
    }
    ::close(fd);
  });
  // 20 clients, each as fast as it can (the server paces each to control.max_requests_per_s): status,
  // cameras, events, session-status in turn.
  std::atomic<int64_t> calls{0}, failed{0};
  std::vector<std::thread> readers;
  for (int i = 0; i < 20; ++i) {
    readers.emplace_back([&, i] {
      auto cl = daemon.Client();
      const char* cmds[] = {"status", "cameras", "events", "session-status"};
      for (int k = i; !stop; ++k) {
        auto r = cl->Call(cmds[k % 4]);
        ++calls;
        if (!r.ok()) {
          ++failed;
          break;
        }
        if (r->result != kResultSuccess) ++failed;
      }
    });
  }
  // The operator's console meanwhile: `status` 20 times a second, its latency measured.
  std::vector<double> status_ms;
  std::thread console([&] {
    auto cl = daemon.Client();
    while (!stop) {
      auto t0 = Clock::now();
      auto r = cl->Call("status");
      if (r.ok() && r->result == kResultSuccess) {
        status_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      } else {
        ++failed;
      }
      std::this_thread::sleep_until(t0 + std::chrono::milliseconds(50));
    }
  });
  std::atomic<double> rss_peak{rss_before};
  std::thread sampler([&] {
    while (!stop) {
      rss_peak = std::max(rss_peak.load(), RssMb(daemon.pid()));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });

  // The protocol run, as rigctl's protocol run does it.
  int late = 0, verified = 0, expected = 0;
  for (const auto& e : expressions) {
    auto r = c->Call("capture", {{"expression", e["expression"]}});
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    EXPECT_EQ(r->result, kResultSuccess) << r->text;
    verified += r->arguments.value("verified", 0);
    expected += r->arguments.value("expected", 0);
    for (const auto& f : r->arguments.value("flags", json::array())) {
      late += f.get<std::string>().rfind("late_release", 0) == 0;
    }
  }
  // At the connection limit (the readers, subscribers and this console, then idle ones): a new client
  // is answered, with a refusal, at once.
  std::vector<int> fillers;
  for (int i = 0; i < 64; ++i) {
    int fd = RawConnect(daemon.socket());
    if (fd < 0) break;
    fillers.push_back(fd);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  auto t0 = Clock::now();
  int probe = RawConnect(daemon.socket());
  ASSERT_GE(probe, 0);
  char buf[512];
  ssize_t n = ::read(probe, buf, sizeof buf);
  const double limit_reply_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  ASSERT_GT(n, 0);
  EXPECT_NE(std::string(buf, static_cast<size_t>(n)).find("connections open"), std::string::npos);
  ::close(probe);
  for (int fd : fillers) ::close(fd);

  stop = true;
  for (auto& t : readers) t.join();
  console.join();
  reader.join();
  sampler.join();
  ::close(stuck);

  const double p99 = Percentile(status_ms, 0.99);
  std::printf(
      "control load: %lld calls, console's status p50 %.1f ms p99 %.1f ms over %zu, "
      "RSS %.0f -> peak %.0f MB, refusal at the limit in %.1f ms, %d/%d verified, %d late\n",
      static_cast<long long>(calls.load()), Percentile(status_ms, 0.5), p99, status_ms.size(), rss_before,
      rss_peak.load(), limit_reply_ms, verified, expected, late);
  // The release bar holds with the real-time fire thread the systemd unit grants (LimitRTPRIO); on a
  // host that refuses SCHED_FIFO it cannot be tested, and the count is reported instead.
  std::ifstream log_file(dir / "rigd.log");
  const std::string log((std::istreambuf_iterator<char>(log_file)), std::istreambuf_iterator<char>());
  if (log.find("SCHED_FIFO not permitted") == std::string::npos) {
    EXPECT_EQ(late, 0);
  } else {
    std::printf("no SCHED_FIFO for rigd here: %d late release(s) reported, not asserted\n", late);
  }
  EXPECT_EQ(verified, 20 * 68);
  EXPECT_EQ(expected, 20 * 68);
  EXPECT_EQ(failed, 0);
  ASSERT_GT(status_ms.size(), 100u);  // the run takes seconds: 20 a second
  EXPECT_LT(p99, 50.0);
  EXPECT_LT(rss_peak.load() - rss_before, 32 * (4.0 + 0.0655));
  EXPECT_LT(limit_reply_ms, 100.0);
  EXPECT_GT(downloads_seen.load(), 0);
  auto final_status = daemon.Client()->Call("status");
  ASSERT_TRUE(final_status.ok());
  EXPECT_EQ(final_status->arguments["images"]["verified"].get<int>(), 20 * 68);
}

}  // namespace
}  // namespace facerig::rigd
