#include "rigd/control/protocol.h"

#include <gtest/gtest.h>

#include <atomic>
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <netinet/in.h>
#include <arpa/inet.h>

#include <chrono>
#include <filesystem>
#include <future>
#include <fstream>
#include <sstream>
#include <thread>
#include <unistd.h>
#include <fmt/format.h>

#include "rigd/control/control_client.h"
#include "rigd/control/control_server.h"
#include "rigd/control/raw_socket_testing.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

TEST(Protocol, ParsesWellFormedRequests) {
  auto r = ParseRequest(R"({"command":"capture","arguments":{"expression":"smile"}})", 1000);
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  EXPECT_EQ(r->command, "capture");
  EXPECT_EQ(r->arguments["expression"], "smile");
  EXPECT_TRUE(ParseRequest(R"({"command":"status"})", 1000).ok());
}

TEST(Protocol, RefusesHostileInputWithClearErrors) {
  struct Case {
    std::string line;
    std::string error;
  };
  std::vector<Case> cases = {
      {"not json", "malformed JSON"},
      {R"({"command":)", "malformed JSON"},
      {"[1,2]", "must be a JSON object"},
      {R"({"arguments":{}})", "missing \"command\""},
      {R"({"command":5})", "missing \"command\""},
      {R"({"command":"../../bin/sh"})", "lower-case"},
      {R"({"command":"status","arguments":[1]})", "must be an object"},
      {R"({"command":"status","extra":1})", "unknown member"},
      {std::string(100, '[') + std::string(100, ']'), "nested deeper"},
      {"\xff\xfe{\"command\":\"x\"}", "malformed JSON"},
      {"", "empty request"},
      {std::string(2000, ' ') + "{}", "over the"},
      {R"({"x":1e400})", "unreadable JSON"},  // a number beyond a double: used to abort rigd
      {R"({"command":"status","arguments":{"n":-1e999}})", "unreadable JSON"},
  };
  for (const auto& c : cases) {
    auto r = ParseRequest(c.line, 1000);
    ASSERT_FALSE(r.ok()) << c.line;
    EXPECT_NE(r.error().message.find(c.error), std::string::npos) << c.line << " -> " << r.error().message;
  }
}

TEST(Protocol, FuzzCorpusNeverCrashes) {
  CommandRegistry reg;
  for (const auto& e : fs::directory_iterator(fs::path(FACERIG_SOURCE_DIR) / "rigd/control/fuzz_corpus")) {
    std::ifstream in(e.path(), std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    auto r = ParseRequest(ss.str(), 65536);
    if (r.ok()) {
      EXPECT_FALSE(reg.Dispatch(*r).ToLine().empty());
    }
  }
}

TEST(Protocol, RegistryDispatchesByNameAndCatches) {
  CommandRegistry reg;
  reg.Register("echo", "returns its arguments", [](const nlohmann::json& a) { return Response::Ok("echo", a); });
  reg.Register("throws", "a buggy handler", [](const nlohmann::json& a) -> Response {
    return Response::Ok(a.at("missing").get<std::string>());
  });
  EXPECT_EQ(reg.Dispatch({"echo", {{"x", 1}}, ""}).arguments["x"], 1);
  EXPECT_EQ(reg.Dispatch({"nope", {}, ""}).result, kResultUnsupported);
  EXPECT_EQ(reg.Dispatch({"throws", nlohmann::json::object(), ""}).result, kResultError);
  auto list = reg.Dispatch({"list-commands", {}, ""});
  EXPECT_EQ(list.arguments["commands"].size(), 3u);
  EXPECT_EQ(ArgString({{"a", 1}}, "a").error().message, "argument 'a' must be a string");
  EXPECT_EQ(*ArgInt({}, "n", 10, 1, 100), 10);
  EXPECT_FALSE(ArgInt({{"n", 1000}}, "n", 10, 1, 100).ok());
}

TEST(ControlServer, UnixSocketModeHostileLinesAndTcpToken) {
  fs::path dir = fs::path(FACERIG_BINARY_DIR) / "test-tmp/control_server";
  fs::remove_all(dir);
  CommandRegistry reg;
  reg.Register("ping", "", [](const nlohmann::json&) { return Response::Ok("pong"); });
  ControlServer::Options o;
  o.socket = dir / "rigd.sock";
  o.max_line_bytes = 1024;
  o.tcp_enabled = true;
  o.tcp_port = 17470 + (getpid() % 1000);
  o.token = "0123456789abcdef0123";
  ControlServer server(o, &reg);
  ASSERT_TRUE(server.Start().ok());
  struct stat st;
  ASSERT_EQ(stat(o.socket.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0660u);

  auto c = ControlClient::Connect(o.socket.string());
  ASSERT_TRUE(c.ok()) << c.error().ToString();
  EXPECT_EQ((*c)->Call("ping")->text, "pong");
  auto bad = (*c)->RawCall("{{{{");
  ASSERT_TRUE(bad.ok());
  EXPECT_NE(bad->find("malformed JSON"), std::string::npos);
  EXPECT_EQ((*c)->Call("ping")->text, "pong");  // the connection survives bad input
  EXPECT_EQ((*c)->Call("format-disk")->result, kResultUnsupported);
  auto huge = (*c)->RawCall(std::string(5000, 'x'));
  ASSERT_TRUE(huge.ok());
  EXPECT_NE(huge->find("over the 1024 byte limit"), std::string::npos);

  auto t_bad = ControlClient::Connect(fmt::format("tcp:127.0.0.1:{}", o.tcp_port), "wrong-token");
  ASSERT_TRUE(t_bad.ok());
  auto denied = (*t_bad)->Call("ping");
  ASSERT_TRUE(denied.ok());
  EXPECT_EQ(denied->result, kResultError);
  EXPECT_NE(denied->text.find("permission denied"), std::string::npos);
  auto t_ok = ControlClient::Connect(fmt::format("tcp:127.0.0.1:{}", o.tcp_port), o.token);
  EXPECT_EQ((*t_ok)->Call("ping")->text, "pong");

  // Subscribers get published events.
  auto sub = ControlClient::Connect(o.socket.string());
  std::thread t([&] {
    while (server.subscribers() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    server.Publish({{"event", "hello"}});
  });
  std::string got;
  ASSERT_TRUE((*sub)->Subscribe([&](const nlohmann::json& ev) {
    got = ev["event"];
    return false;
  }).ok());
  t.join();
  EXPECT_EQ(got, "hello");
  server.Stop();
  EXPECT_FALSE(fs::exists(o.socket));
}

// Subscribing while events are being published (a capture's downloads): every subscription is
// acknowledged before its first event, so the client never reads an event as the ack.
TEST(ControlServer, SubscribeDuringAStreamOfEvents) {
  fs::path dir = fs::path(FACERIG_BINARY_DIR) / "test-tmp/control_server_stream";
  fs::remove_all(dir);
  CommandRegistry reg;
  ControlServer::Options o;
  o.socket = dir / "rigd.sock";
  ControlServer server(o, &reg);
  ASSERT_TRUE(server.Start().ok());
  std::atomic<bool> stop{false};
  std::thread publisher([&] {
    for (int i = 0; !stop; ++i) server.Publish({{"event", "download"}, {"done", i}});
  });
  int acknowledged = 0;
  for (int k = 0; k < 200; ++k) {
    auto sub = ControlClient::Connect(o.socket.string());
    ASSERT_TRUE(sub.ok());
    int events = 0;
    Status s = (*sub)->Subscribe([&](const nlohmann::json& ev) {
      EXPECT_EQ(ev.value("event", ""), "download");
      return ++events < 3;
    });
    EXPECT_TRUE(s.ok()) << "subscription " << k << ": " << s.error().ToString();
    acknowledged += s.ok();
  }
  stop = true;
  publisher.join();
  EXPECT_EQ(acknowledged, 200);
  server.Stop();
}

using testing::RawConnect;
using testing::RawTcpConnect;
using testing::ReadAll;

// Polls `pred` for up to `seconds` (a liveness bound: the daemon answers at all, not how fast).
template <typename P>
bool Eventually(P pred, double seconds = 10) {
  auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return pred();
}

struct TestServer {
  explicit TestServer(const std::string& name, ControlServer::Options o = {}) {
    dir = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / name;
    fs::remove_all(dir);
    reg.Register("ping", "", [](const nlohmann::json&) { return Response::Ok("pong"); });
    o.socket = dir / "rigd.sock";
    server = std::make_unique<ControlServer>(o, &reg);
    EXPECT_TRUE(server->Start().ok());
    socket = o.socket;
  }
  bool Pings() {
    auto c = ControlClient::Connect(socket.string());
    if (!c.ok()) return false;
    auto r = (*c)->Call("ping");
    return r.ok() && r->text == "pong";
  }
  fs::path dir, socket;
  CommandRegistry reg;
  std::unique_ptr<ControlServer> server;
};

TEST(ControlServer, AnOverflowingNumberGetsAnErrorAndTheConnectionLives) {
  TestServer t("control_overflow");
  auto c = ControlClient::Connect(t.socket.string());
  ASSERT_TRUE(c.ok());
  auto r = (*c)->RawCall(R"({"x":1e400})");
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  EXPECT_NE(r->find("unreadable JSON"), std::string::npos) << *r;
  EXPECT_EQ((*c)->Call("ping")->text, "pong");
}

TEST(ControlServer, ASubscriberThatNeverReadsIsDroppedAndFreezesNothing) {
  ControlServer::Options o;
  o.max_queued_bytes = 1 << 20;
  TestServer t("control_stuck_subscriber", o);
  int fd = RawConnect(t.socket.string());
  ASSERT_GE(fd, 0);
  const std::string sub = "{\"command\":\"subscribe\"}\n";
  ASSERT_EQ(::write(fd, sub.data(), sub.size()), static_cast<ssize_t>(sub.size()));
  ASSERT_TRUE(Eventually([&] { return t.server->subscribers() == 1; }));
  // ~3 captures' worth of 7 kB events used to fill the socket and block Publish under the server lock;
  // 2000 of them (14 MB) are far past the socket buffers and the 1 MB queue.
  const nlohmann::json ev = {{"event", "download"}, {"pad", std::string(7000, 'x')}};
  auto publisher = std::async(std::launch::async, [&] {
    for (int i = 0; i < 2000; ++i) t.server->Publish(ev);
  });
  ASSERT_EQ(publisher.wait_for(std::chrono::seconds(30)), std::future_status::ready) << "Publish blocked";
  EXPECT_TRUE(Eventually([&] { return t.server->subscribers() == 0; }));  // dropped
  EXPECT_TRUE(t.Pings());  // and everyone else is served
  // When it reads at last, the stream ends with a `lagged` event saying how much it missed.
  std::string all;
  char buf[65536];
  ssize_t n;
  while ((n = ::read(fd, buf, sizeof buf)) > 0) all.append(buf, static_cast<size_t>(n));
  ASSERT_GE(all.size(), 2u);
  size_t last = all.rfind('\n', all.size() - 2);
  auto tail = nlohmann::json::parse(all.substr(last == std::string::npos ? 0 : last + 1));
  EXPECT_EQ(tail["event"], "lagged") << tail.dump();
  EXPECT_GT(tail["dropped_events"].get<int>(), 0);
  ::close(fd);
}

TEST(ControlServer, ConnectionsAreBoundedAndIdleOnesClosed) {
  ControlServer::Options o;
  o.max_connections = 4;
  o.idle_timeout_s = 1;
  TestServer t("control_bounded", o);
  std::vector<int> fds;
  for (int i = 0; i < 4; ++i) fds.push_back(RawConnect(t.socket.string()));
  ASSERT_TRUE(Eventually([&] { return t.server->connections() == 4; }));
  // The fifth is told why and closed.
  auto c = ControlClient::Connect(t.socket.string());
  ASSERT_TRUE(c.ok());
  auto r = (*c)->Call("ping");
  if (r.ok()) {
    EXPECT_EQ(r->result, kResultError);
    EXPECT_NE(r->text.find("connections open"), std::string::npos) << r->text;
  }
  // The four idle ones are closed after idle_timeout_s; then the daemon answers again.
  for (int fd : fds) {
    char b;
    EXPECT_EQ(::read(fd, &b, 1), 0);  // EOF: the server closed it (read blocks until then)
    ::close(fd);
  }
  EXPECT_TRUE(Eventually([&] { return t.Pings(); }));
}

TEST(ControlServer, TheAcceptLoopSurvivesRunningOutOfFileDescriptors) {
  TestServer t("control_emfile");
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &old), 0);
  // Use up every descriptor but a few, so the server's accept fails with EMFILE.
  std::vector<int> hogs;
  rlimit low = old;
  low.rlim_cur = std::min<rlim_t>(old.rlim_cur, 256);
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &low), 0);
  while (true) {
    int fd = ::open("/dev/null", O_RDONLY);
    if (fd < 0) break;
    hogs.push_back(fd);
  }
  ASSERT_FALSE(hogs.empty());
  ::close(hogs.back());  // one for the client's socket; none left for the server's accept
  hogs.pop_back();
  int fd = RawConnect(t.socket.string());
  ASSERT_GE(fd, 0);
  const std::string ping = "{\"command\":\"ping\"}\n";
  ASSERT_EQ(::write(fd, ping.data(), ping.size()), static_cast<ssize_t>(ping.size()));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // accept fails and re-arms meanwhile
  for (int h : hogs) ::close(h);
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &old), 0);
  // Once descriptors are free the pending connection is accepted and answered.
  std::string reply;
  char buf[256];
  ssize_t n;
  while (reply.find('\n') == std::string::npos && (n = ::read(fd, buf, sizeof buf)) > 0) reply.append(buf, n);
  EXPECT_NE(reply.find("pong"), std::string::npos) << reply;
  ::close(fd);
  EXPECT_TRUE(t.Pings());
}

int ThreadCount() {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator("/proc/self/task")) ++n;
  return n;
}

TEST(ControlServer, EventsCarryIdsAndASubscriberResumesAfterTheLastItSaw) {
  ControlServer::Options o;
  o.event_history = 5;
  TestServer t("control_resume", o);
  std::vector<int64_t> ids;
  for (int i = 0; i < 8; ++i) ids.push_back(t.server->Publish({{"event", "download"}, {"done", i}}));
  for (size_t i = 1; i < ids.size(); ++i) EXPECT_EQ(ids[i], ids[i - 1] + 1);
  // Resume after the 6th: the 7th and 8th come from the history, then live events.
  auto c = ControlClient::Connect(t.socket.string());
  ASSERT_TRUE(c.ok());
  std::vector<int64_t> got;
  std::thread live([&] {
    ASSERT_TRUE(Eventually([&] { return t.server->subscribers() == 1; }));
    t.server->Publish({{"event", "download"}, {"done", 8}});
  });
  ASSERT_TRUE((*c)->Subscribe(
                      [&](const nlohmann::json& ev) {
                        got.push_back(ev["id"].get<int64_t>());
                        return got.size() < 3;
                      },
                      ids[5])
                  .ok());
  live.join();
  EXPECT_EQ(got, (std::vector<int64_t>{ids[6], ids[7], ids[7] + 1}));
  // From before the history: the ack says how many are gone and names the option.
  auto old = ControlClient::Connect(t.socket.string());
  auto ack = (*old)->Call("subscribe", {{"since", ids[0]}});
  ASSERT_TRUE(ack.ok());
  EXPECT_EQ(ack->result, kResultSuccess);
  EXPECT_EQ(ack->arguments["missed"].get<int64_t>(), 3);  // 9 published, the last 5 kept: ids 2..4 are gone
  EXPECT_NE(ack->text.find("control.event_history"), std::string::npos) << ack->text;
  auto bad = ControlClient::Connect(t.socket.string());
  auto refused = (*bad)->Call("subscribe", {{"since", "yesterday"}});
  ASSERT_TRUE(refused.ok());
  EXPECT_EQ(refused->result, kResultError);
}

TEST(ControlServer, ALaggedSubscriberIsToldWhereToResumeAndLosesNothingThatWay) {
  ControlServer::Options o;
  o.max_queued_bytes = 256 << 10;
  o.event_history = 100000;
  TestServer t("control_lag_resume", o);
  int fd = RawConnect(t.socket.string());
  ASSERT_GE(fd, 0);
  const std::string sub = "{\"command\":\"subscribe\"}\n";
  ASSERT_EQ(::write(fd, sub.data(), sub.size()), static_cast<ssize_t>(sub.size()));
  ASSERT_TRUE(Eventually([&] { return t.server->subscribers() == 1; }));
  const int kEvents = 1000;  // 7 MB: past the socket buffers and the queue
  int64_t last = 0;
  for (int i = 0; i < kEvents; ++i) last = t.server->Publish({{"event", "download"}, {"pad", std::string(7000, 'x')}});
  ASSERT_TRUE(Eventually([&] { return t.server->subscribers() == 0; }));
  // What it read, then the `lagged` event with the id to resume after.
  std::string all = ReadAll(fd);
  ::close(fd);
  std::vector<int64_t> seen;
  nlohmann::json lagged;
  std::istringstream lines(all);
  std::string line;
  std::getline(lines, line);  // the ack
  while (std::getline(lines, line)) {
    auto ev = nlohmann::json::parse(line);
    if (ev["event"] == "lagged") lagged = ev;
    else seen.push_back(ev["id"].get<int64_t>());
  }
  ASSERT_FALSE(lagged.is_null());
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(lagged["resume_id"].get<int64_t>(), seen.back());
  EXPECT_LT(seen.size(), static_cast<size_t>(kEvents));
  // Resuming from there delivers the rest: together, every event once, in order.
  auto c = ControlClient::Connect(t.socket.string());
  ASSERT_TRUE((*c)->Subscribe(
                      [&](const nlohmann::json& ev) {
                        seen.push_back(ev["id"].get<int64_t>());
                        return seen.back() < last;
                      },
                      lagged["resume_id"].get<int64_t>())
                  .ok());
  ASSERT_EQ(seen.size(), static_cast<size_t>(kEvents));
  for (size_t i = 1; i < seen.size(); ++i) ASSERT_EQ(seen[i], seen[i - 1] + 1) << i;
}

// Rig commands that take long (a capture) never hold up reads, however many are queued: they run on
// their own workers. With one shared pool the pings below would wait behind the blocked rig commands.
TEST(ControlServer, ReadsAreAnsweredWhileRigCommandsBlock) {
  ControlServer::Options o;
  o.read_threads = 2;
  o.rig_threads = 2;
  TestServer t("control_pools", o);
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<int> rig_started{0};
  t.reg.Register(
      "slow-capture", "",
      [&](const nlohmann::json&) {
        ++rig_started;
        released.wait();
        return Response::Ok("captured");
      },
      CommandKind::kRig);
  std::vector<std::future<std::string>> rig;
  for (int i = 0; i < 4; ++i) {  // more than every worker of both pools together
    rig.push_back(std::async(std::launch::async, [&] {
      auto c = ControlClient::Connect(t.socket.string());
      auto r = (*c)->Call("slow-capture");
      return r.ok() ? r->text : r.error().message;
    }));
  }
  ASSERT_TRUE(Eventually([&] { return rig_started == 2; }));
  for (int i = 0; i < 20; ++i) EXPECT_TRUE(t.Pings()) << i;
  release.set_value();
  for (auto& f : rig) EXPECT_EQ(f.get(), "captured");
}

TEST(ControlServer, ThreadsDoNotGrowWithConnections) {
  TestServer t("control_threads");
  ASSERT_TRUE(t.Pings());
  const int before = ThreadCount();
  std::vector<int> fds;
  for (int i = 0; i < 30; ++i) fds.push_back(RawConnect(t.socket.string()));
  ASSERT_TRUE(Eventually([&] { return t.server->connections() == 30; }));
  EXPECT_EQ(ThreadCount(), before);  // a thread per connection used to add 30 (8 MB stacks each)
  for (int fd : fds) ::close(fd);
  EXPECT_TRUE(Eventually([&] { return t.server->connections() == 0; }));  // forgotten as they close
}

// Over the rate a client is paced, not refused: every request is answered, no faster than the bucket
// refills, and other connections have buckets of their own.
TEST(ControlServer, RequestRateIsBoundedPerConnection) {
  ControlServer::Options o;
  o.max_requests_per_s = 20;
  TestServer t("control_rate", o);
  auto c = ControlClient::Connect(t.socket.string());
  ASSERT_TRUE(c.ok());
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 60; ++i) ASSERT_EQ((*c)->Call("ping")->text, "pong") << i;
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // A bucket of 20 refilled at 20/s: the other 40 take at least 40/20 s, less one token's slack.
  EXPECT_GE(secs, 39.0 / 20);
  EXPECT_GE(t.server->rate_limited(), 39);
  // Another client is not held back by this one's pace.
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_TRUE(t.Pings());
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
}

// Stop returns however its timers stand: a housekeeping round already due when Stop cancels the timer
// (its handler queued, no longer cancellable) must not arm the next one, or the I/O thread never runs
// out of work and Stop's join waits for ever (seen once under load). A round every 0.1 ms makes that
// the common case here.
TEST(ControlServer, StopsWhileHousekeepingIsDue) {
  ControlServer::Options o;
  o.housekeeping_s = 1e-4;
  for (int i = 0; i < 300; ++i) {
    TestServer t("control_stop", o);
    if (i % 50 == 0) {
      EXPECT_TRUE(t.Pings()) << i;
    }
  }
}

TEST(ControlServer, UnauthenticatedTcpIsBoundedAndTimedOut) {
  ControlServer::Options o;
  o.tcp_enabled = true;
  o.tcp_port = 18470 + (getpid() % 1000);
  o.token = "0123456789abcdef0123";
  o.max_unauthenticated = 2;
  o.handshake_timeout_s = 0.5;
  TestServer t("control_unauth", o);
  int a = RawTcpConnect(o.tcp_port), b = RawTcpConnect(o.tcp_port);
  ASSERT_GE(a, 0);
  ASSERT_GE(b, 0);
  ASSERT_TRUE(Eventually([&] { return t.server->connections() == 2; }));
  // A third that has not authenticated is refused at once; Unix clients are not affected.
  auto third = ControlClient::Connect(fmt::format("tcp:127.0.0.1:{}", o.tcp_port), o.token);
  ASSERT_TRUE(third.ok());
  auto r = (*third)->Call("ping");
  if (r.ok()) {
    EXPECT_NE(r->text.find("not yet authenticated"), std::string::npos) << r->text;
  }
  EXPECT_TRUE(t.Pings());
  // The two silent ones are closed after the handshake timeout (EOF), long before the idle timeout.
  const auto start = std::chrono::steady_clock::now();
  EXPECT_EQ(ReadAll(a), "");
  EXPECT_EQ(ReadAll(b), "");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 5.0);
  ::close(a);
  ::close(b);
  // A wrong token closes the connection after its reply.
  int w = RawTcpConnect(o.tcp_port);
  const std::string bad = "{\"command\":\"ping\",\"token\":\"nope\"}\n{\"command\":\"ping\",\"token\":\"nope\"}\n";
  ASSERT_EQ(::write(w, bad.data(), bad.size()), static_cast<ssize_t>(bad.size()));
  std::string reply = ReadAll(w);
  ::close(w);
  EXPECT_NE(reply.find("permission denied"), std::string::npos);
  EXPECT_EQ(std::count(reply.begin(), reply.end(), '\n'), 1) << reply;  // one reply, then closed
  auto good = ControlClient::Connect(fmt::format("tcp:127.0.0.1:{}", o.tcp_port), o.token);
  EXPECT_EQ((*good)->Call("ping")->text, "pong");
}

// A client that sends requests and never reads the replies: the server stops reading from it once
// max_queued_bytes of replies wait, instead of buffering without bound; everyone else is served.
TEST(ControlServer, AClientThatNeverReadsItsRepliesIsNotBuffered) {
  ControlServer::Options o;
  o.max_queued_bytes = 64 << 10;
  o.max_requests_per_s = 0;
  TestServer t("control_unread_replies", o);
  t.reg.Register("big", "", [](const nlohmann::json&) { return Response::Ok(std::string(4000, 'y')); });
  int fd = RawConnect(t.socket.string());
  ASSERT_GE(fd, 0);
  int flags = fcntl(fd, F_GETFL);
  fcntl(fd, F_SETFL, flags | O_NONBLOCK);
  const std::string req = "{\"command\":\"big\"}\n";
  size_t sent = 0;
  // Write until the socket refuses more (the server stopped reading) or 64 MB of replies were asked.
  for (int i = 0; i < 16000; ++i) {
    ssize_t n = ::write(fd, req.data(), req.size());
    if (n <= 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      n = ::write(fd, req.data(), req.size());
      if (n <= 0) break;
    }
    sent += static_cast<size_t>(n);
  }
  EXPECT_LT(sent, 16000 * req.size()) << "the server kept reading requests whose replies nobody reads";
  EXPECT_TRUE(t.Pings());
  ::close(fd);
}

TEST(ControlServer, ConstantTimeEquals) {
  EXPECT_TRUE(ConstantTimeEquals("abc", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abcd"));
  EXPECT_FALSE(ConstantTimeEquals("", "a"));
}

}  // namespace
}  // namespace facerig::rigd
