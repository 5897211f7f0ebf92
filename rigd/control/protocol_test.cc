#include "rigd/control/protocol.h"

#include <gtest/gtest.h>

#include <atomic>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <unistd.h>
#include <fmt/format.h>

#include "rigd/control/control_client.h"
#include "rigd/control/control_server.h"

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

TEST(ControlServer, ConstantTimeEquals) {
  EXPECT_TRUE(ConstantTimeEquals("abc", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abcd"));
  EXPECT_FALSE(ConstantTimeEquals("", "a"));
}

}  // namespace
}  // namespace facerig::rigd
