// rigd as a process: SIGKILL in the middle of downloads and a restart lose nothing and duplicate
// nothing; hostile commands never crash it; SIGHUP with a bad file keeps the old config; SIGTERM exits.
#include <sys/stat.h>

#include <atomic>
#include <cstdlib>
#include <set>

#include "common/db/sqlite.h"
#include "common/fs/atomic_file.h"
#include "common/fs/checksum.h"
#include "tests/daemon_process.h"
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

struct Env {
  explicit Env(const std::string& name, const json& extra = {}) {
    dir = testing::TestDir(name);
    config = testing::WriteSimConfig(dir, extra);
    daemon = std::make_unique<testing::DaemonProcess>(config, dir / "state");
  }
  fs::path dir, config;
  std::unique_ptr<testing::DaemonProcess> daemon;
};

// Starts a capture of "neutral" on `env`'s rigd (in `capturer`) and returns once `downloads` images are
// in and every body has reported its file (no image 'expected'): the sim bodies live inside rigd, but
// real bodies finish writing their cards whatever the host does, so that is when a kill is realistic.
void CaptureUntilMidDownload(Env& env, int downloads, std::thread* capturer) {
  std::atomic<int> seen{0};
  std::thread watcher([&] {
    auto sub = env.daemon->Client();
    (void)sub->Subscribe([&](const json& ev) {
      if (ev.value("event", "") == "download") seen = ev["done"].get<int>();
      return seen < downloads;
    });
  });
  *capturer = std::thread([&env] { (void)env.daemon->Client()->Call("capture", {{"expression", "neutral"}}); });
  watcher.join();
  Database::Options ro;
  ro.read_only = true;
  auto db = Database::Open(env.dir / "state/rigd.sqlite", ro);
  ASSERT_TRUE(db.ok());
  for (int i = 0; i < 1000; ++i) {
    auto st = db->Prepare(
        "SELECT COUNT(*) FROM images i JOIN captures c ON c.id = i.capture_id "
        "WHERE c.kind = 'subject' AND i.state = 'expected'");
    if (st.ok() && st->Step().value_or(false) && st->ColumnInt(0) == 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_GE(seen.load(), downloads);
}

TEST(Daemon, SigkillMidDownloadThenRestartVerifiesEveryImageOnce) {
  // Slow buses (0.5 MB/s) so that a capture's downloads take seconds.
  // (Resume of images still 'expected', matched by card listing, is covered in-process in faults_test.)
  Env env("daemon_sigkill",
          {{"sim", {{"image_scale", 1.0 / 16}, {"bus_mb_per_s", 0.5}}}, {"capture", {{"file_timeout_ms", 20000}}}});
  env.daemon->Start();
  auto c = env.daemon->Client();
  ASSERT_EQ(c->Call("subject-add", {{"subject", "S0300"}, {"consent", "research"}})->result, kResultSuccess);
  // The pre-flight gate: no session before a passing pre-flight.
  auto gated = c->Call("session-start", {{"subject", "S0300"}});
  ASSERT_EQ(gated->result, kResultError);
  EXPECT_NE(gated->text.find("pre-flight has not passed"), std::string::npos) << gated->text;
  ASSERT_EQ(c->Call("preflight")->result, kResultSuccess);
  ASSERT_EQ(c->Call("session-start", {{"subject", "S0300"}})->result, kResultSuccess);
  // Kill once 20 files are in and every body has reported its file.
  std::thread capturer;
  CaptureUntilMidDownload(env, 20, &capturer);
  env.daemon->Signal(SIGKILL);
  env.daemon->Wait();
  capturer.join();

  {  // Mid-download state as SQLite recorded it.
    auto db = Database::Open(env.dir / "state/rigd.sqlite");
    ASSERT_TRUE(db.ok());
    auto st = db->Prepare(
        "SELECT COUNT(*) FROM images i JOIN captures c ON c.id = i.capture_id "
        "WHERE c.kind = 'subject' AND i.state != 'verified'");
    ASSERT_TRUE(st->Step().value());
    EXPECT_GT(st->ColumnInt(0), 0) << "the kill came too late to test a resume";
  }
  env.daemon->Start();  // resume runs before the socket opens
  auto c2 = env.daemon->Client();
  auto status = c2->Call("status");
  ASSERT_TRUE(status.ok());
  EXPECT_EQ(status->arguments["images"]["verified"], 68) << status->arguments.dump();

  auto db = Database::Open(env.dir / "state/rigd.sqlite");
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(*db->IntegrityCheck(), "ok");
  auto st = db->Prepare("SELECT path, sha256, state, card_name FROM images");
  std::set<std::string> paths, card_files;
  int rows = 0;
  while (st->Step().value()) {
    ++rows;
    EXPECT_EQ(st->ColumnText(2), "verified");
    EXPECT_TRUE(paths.insert(st->ColumnText(0)).second) << "two images share a file";
    EXPECT_EQ(*Sha256File(st->ColumnText(0)), st->ColumnText(1));
  }
  EXPECT_EQ(rows, 68);
  // Every card is empty again (each file was taken exactly once, then deleted after verification), and
  // the capture folder holds exactly the 68 images.
  for (const auto& e : fs::directory_iterator(env.dir / "state/sim/cards")) {
    EXPECT_TRUE(fs::is_empty(e.path() / "DCIM/100CANON")) << e.path();
  }
  int jpgs = 0;
  fs::path folder = fs::path(*paths.begin()).parent_path();
  for (const auto& e : fs::directory_iterator(folder)) jpgs += e.path().extension() == ".jpg";
  EXPECT_EQ(jpgs, 68);
  auto cap = c2->Call("capture-info", {{"capture", 1}});
  ASSERT_TRUE(cap.ok());
  EXPECT_EQ(cap->arguments["status"], "complete") << cap->arguments.dump();
  env.daemon->Signal(SIGTERM);
  EXPECT_EQ(env.daemon->Wait(), 0);
}

// A capture flagged for its timing alone, rigd SIGKILLed in the middle of its download: after the restart's
// resume it is still flagged, with the spread and the flags the trigger measured, and every image is
// verified. (It used to come out `complete`: the verdict lived in memory until the download ended.)
TEST(Daemon, SigkillMidDownloadKeepsTheTimingVerdict) {
  // 0.5 ms under the 1 ms flash: flagged "spread" by its timing only; slow buses make the download long.
  Env env("daemon_sigkill_verdict", {{"sim", {{"image_scale", 1.0 / 16}, {"bus_mb_per_s", 0.5}}},
                                     {"capture", {{"file_timeout_ms", 20000}, {"spread_limit_ms", 0.5}}}});
  env.daemon->Start();
  auto c = env.daemon->Client();
  ASSERT_EQ(c->Call("subject-add", {{"subject", "S0320"}, {"consent", "research"}})->result, kResultSuccess);
  ASSERT_EQ(c->Call("preflight")->result, kResultSuccess);
  ASSERT_EQ(c->Call("session-start", {{"subject", "S0320"}})->result, kResultSuccess);
  std::thread capturer;
  CaptureUntilMidDownload(env, 10, &capturer);
  double spread_before = -2;
  std::string flags_before;
  {
    Database::Options ro;
    ro.read_only = true;
    auto db = Database::Open(env.dir / "state/rigd.sqlite", ro);
    ASSERT_TRUE(db.ok());
    auto st = db->Prepare("SELECT spread_ms, timing_flags, status FROM captures WHERE kind = 'subject'");
    ASSERT_TRUE(st.ok() && st->Step().value_or(false));
    spread_before = st->ColumnDouble(0);
    flags_before = st->ColumnText(1);
    EXPECT_EQ(st->ColumnText(2), "downloading");
  }
  env.daemon->Signal(SIGKILL);
  env.daemon->Wait();
  capturer.join();
  EXPECT_EQ(flags_before.rfind("spread", 0), 0u) << flags_before;
  EXPECT_GT(spread_before, 0.5);
  env.daemon->Start();
  auto c2 = env.daemon->Client();
  auto cap = c2->Call("capture-info", {{"capture", 1}});
  ASSERT_TRUE(cap.ok());
  EXPECT_EQ(cap->arguments["status"], "flagged") << cap->arguments.dump();
  EXPECT_EQ(cap->arguments["spread_ms"].get<double>(), spread_before);
  EXPECT_EQ(cap->arguments["flags"].get<std::string>(), flags_before);  // every image verified: timing flags only
  EXPECT_EQ(c2->Call("status")->arguments["images"]["verified"], 68);
  env.daemon->Signal(SIGTERM);
  EXPECT_EQ(env.daemon->Wait(), 0);
}

// A console polling `cameras` never blocks a capture, and reads are answered during a capture (from
// the last known status) instead of "busy".
TEST(Daemon, PollingReadsAndCapturesDoNotStarveEachOther) {
  Env env("daemon_polling");
  env.daemon->Start();
  auto c = env.daemon->Client();
  ASSERT_EQ(c->Call("subject-add", {{"subject", "S0310"}, {"consent", "research"}})->result, kResultSuccess);
  ASSERT_EQ(c->Call("preflight")->result, kResultSuccess);
  ASSERT_EQ(c->Call("session-start", {{"subject", "S0310"}})->result, kResultSuccess);
  std::atomic<bool> stop{false};
  std::atomic<int> reads{0}, refused_reads{0}, cached{0};
  std::thread poller([&] {
    auto p = env.daemon->Client();
    while (!stop) {
      // As fast as it can: the server paces it (control.max_requests_per_s), it never refuses it.
      auto r = p->Call("cameras");
      if (!r.ok()) continue;
      ++reads;
      if (r->result != kResultSuccess) ++refused_reads;
      if (r->arguments.value("cached", false)) ++cached;
    }
  });
  int busy = 0;
  for (const char* e : {"neutral", "smile", "mouth_stretch"}) {
    auto r = c->Call("capture", {{"expression", e}});
    ASSERT_TRUE(r.ok());
    if (r->text.find("busy") != std::string::npos) ++busy;
    else EXPECT_EQ(r->result, kResultSuccess) << r->text;
  }
  stop = true;
  poller.join();
  EXPECT_EQ(busy, 0);           // used to be 50 of 50 with a polling console
  EXPECT_EQ(refused_reads, 0);  // reads are never refused
  EXPECT_GT(reads, 3);
  EXPECT_GT(cached, 0);         // some were answered during a capture
  // Personal data on disk is not readable by other users.
  struct stat st{};
  ASSERT_EQ(stat((env.dir / "state/rigd.sqlite").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0007, 0u) << std::oct << st.st_mode;
  int photos = 0;
  for (const auto& e : fs::recursive_directory_iterator(env.dir / "state/sessions")) {
    ASSERT_EQ(stat(e.path().c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 0007, 0u) << e.path() << " " << std::oct << st.st_mode;
    photos += e.path().extension() == ".jpg";
  }
  EXPECT_GE(photos, 3 * 68);
}

TEST(Daemon, HostileCommandsGetClearErrorsAndNeverCrashIt) {
  Env env("daemon_hostile");
  env.daemon->Start();
  struct stat sb;
  ASSERT_EQ(stat(env.daemon->socket().c_str(), &sb), 0);
  EXPECT_EQ(sb.st_mode & 0777, 0660u);
  auto c = env.daemon->Client();
  std::vector<std::pair<std::string, std::string>> raw = {
      {"{not json", "malformed JSON"},
      {"[]", "must be a JSON object"},
      {R"({"command":"status","arguments":"x"})", "must be an object"},
      {R"({"command":"rm -rf /"})", "lower-case"},
      {std::string(200, '{'), "nested deeper"},
      {R"({"command":"capture","arguments":{"expression":"../../../etc/passwd"}})", "expression"},
      {R"({"command":"subject-add","arguments":{"subject":"../x","consent":"research"}})", "subject id"},
      {R"({"command":"subject-add","arguments":{"subject":"S1"}})", "consent"},
      {R"({"command":"session-start","arguments":{"subject":"S999"}})", "pre-flight has not passed"},
      {R"({"command":"session-start","arguments":{"subject":"S999","force":true}})", "no subject S999"},
      {R"({"command":"calibrate-lag","arguments":{"shots":"ten"}})", "must be an integer"},
      {R"({"command":"calibrate-lag","arguments":{"shots":100000}})", "must be in"},
      {R"({"command":"calibrate-intrinsics","arguments":{"shots":0}})", "shots"},
      {R"({"command":"calibrate-intrinsics","arguments":{"first":"a"}})", "must be an integer"},
      {R"({"command":"sim-fault","arguments":{"kind":"meteor"}})", "unknown fault kind"},
      {R"({"command":"capture-info","arguments":{"capture":-1}})", "must be in"},
      {R"({"command":"shutdown-everything"})", "unknown command"},
  };
  for (const auto& [line, expect] : raw) {
    auto r = c->RawCall(line);
    ASSERT_TRUE(r.ok()) << line;
    EXPECT_NE(r->find(expect), std::string::npos) << line << " -> " << *r;
  }
  auto big = c->RawCall(std::string(100000, 'a'));
  ASSERT_TRUE(big.ok());
  EXPECT_NE(big->find("byte limit"), std::string::npos);
  // Still alive and answering on a new connection.
  auto again = env.daemon->Client()->Call("status");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->result, kResultSuccess);
  auto list = env.daemon->Client()->Call("list-commands");
  EXPECT_GE(list->arguments["commands"].size(), 15u);
  env.daemon->Signal(SIGTERM);
  EXPECT_EQ(env.daemon->Wait(), 0);
}

// A SIGHUP the moment the socket exists (systemd's reload right after start) reloads; it used to kill
// rigd (the signal handlers were installed after the socket opened: 12 of 15 starts died by hand, and
// SighupWithABadFileKeepsTheOldConfig failed once under CI load).
TEST(Daemon, SighupAsSoonAsTheSocketExists) {
  for (int i = 0; i < 5; ++i) {
    Env env("daemon_early_hup");
    env.daemon->Start(SIGHUP);
    auto c = env.daemon->Client();
    ASSERT_TRUE(c);
    ASSERT_EQ(c->Call("status")->result, kResultSuccess) << i;
    env.daemon->Signal(SIGTERM);
    EXPECT_EQ(env.daemon->Wait(), 0) << i;
  }
}

TEST(Daemon, SighupWithABadFileKeepsTheOldConfig) {
  Env env("daemon_sighup");
  env.daemon->Start();
  std::string good = *ReadFile(env.config);
  auto c = env.daemon->Client();
  // The newest event's kind once it is `want`, polled (a reload takes longer on a loaded or
  // sanitizer-instrumented build than any fixed sleep would allow).
  auto newest_becomes = [&](const std::string& want) {
    std::string kind;
    for (int i = 0; i < 200 && kind != want; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      auto ev = c->Call("events", {{"limit", 1}});
      if (ev.ok() && !ev->arguments["events"].empty()) kind = ev->arguments["events"][0]["kind"];
    }
    return kind;
  };
  ASSERT_TRUE(AtomicWriteFile(env.config, "{ \"capture\": { \"spread_limit_ms\": \"five\" } ").ok());
  env.daemon->Signal(SIGHUP);
  EXPECT_EQ(newest_becomes("reload_failed"), "reload_failed");
  ASSERT_EQ(c->Call("status")->result, kResultSuccess);
  ASSERT_TRUE(AtomicWriteFile(env.config, good).ok());
  env.daemon->Signal(SIGHUP);
  EXPECT_EQ(newest_becomes("reload"), "reload");
  env.daemon->Signal(SIGTERM);
  EXPECT_EQ(env.daemon->Wait(), 0);
}

}  // namespace
}  // namespace facerig::rigd

namespace facerig::rigd {
namespace {

// Reloads in a loop while clients hammer every read command (deploy/run-sanitizers.sh runs it for 60 s
// under ASan/UBSan: FACERIG_RELOAD_STRESS_S, default 3 s here): good and bad files by turns, through
// SIGHUP and through config-reload. rigd keeps answering, a bad file is refused naming its field and
// keeps the running config, a good one applies, and the operator's set-compensation survives every
// reload. (The controller used to be replaced under the connection threads' feet, the toggle undone.)
TEST(Daemon, ReloadInALoopWhileClientsReadKeepsAnsweringAndKeepsCompensation) {
  const char* env_s = std::getenv("FACERIG_RELOAD_STRESS_S");
  const double seconds = env_s ? std::atof(env_s) : 3.0;
  Env env("daemon_reload_stress");
  env.daemon->Start();
  auto c = env.daemon->Client();
  ASSERT_EQ(c->Call("set-compensation", {{"enabled", false}})->result, kResultSuccess);
  const json base = json::parse(*ReadFile(env.config));
  std::atomic<bool> stop{false};
  std::atomic<int> answered{0}, failed{0};
  std::vector<std::thread> readers;
  for (int t = 0; t < 3; ++t) {
    readers.emplace_back([&, t] {
      auto r = env.daemon->Client();
      const std::vector<std::pair<const char*, json>> cmds = {
          {"status", json::object()},         {"cameras", {{"refresh", false}}},  {"events", {{"limit", 20}}},
          {"session-status", json::object()}, {"capture-info", {{"capture", 1}}}, {"config-test", json::object()},
          {"subject-list", json::object()},   {"list-commands", json::object()}};
      for (size_t i = 0; !stop; ++i) {
        const auto& [cmd, args] = cmds[(i + static_cast<size_t>(t)) % cmds.size()];
        auto rep = r->Call(cmd, args);
        if (!rep.ok()) {  // the connection broke: rigd did not answer
          ++failed;
          r = env.daemon->Client();
          continue;
        }
        ++answered;
      }
    });
  }
  int reloads = 0, refused = 0;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  for (int k = 0; std::chrono::steady_clock::now() < end; ++k) {
    json cfg = base;
    const bool bad = k % 4 == 3;
    if (bad) {
      cfg["capture"]["spread_limit_ms"] = "five";
    } else {
      cfg["capture"]["calibration_shots"] = 1 + k % 5;
    }
    ASSERT_TRUE(AtomicWriteFile(env.config, cfg.dump(2)).ok());
    if (k % 2 == 0) {
      env.daemon->Signal(SIGHUP);
      std::this_thread::sleep_for(std::chrono::milliseconds(30));
    } else {
      auto rep = c->Call("config-reload");
      ASSERT_TRUE(rep.ok()) << "rigd stopped answering after " << reloads << " reloads";
      if (bad) {
        EXPECT_EQ(rep->result, kResultError);
        EXPECT_NE(rep->text.find("running config is kept"), std::string::npos) << rep->text;
        EXPECT_NE(rep->text.find("/capture/spread_limit_ms"), std::string::npos) << rep->text;
        ++refused;
      } else {
        EXPECT_EQ(rep->result, kResultSuccess) << rep->text;
      }
    }
    ++reloads;
  }
  stop = true;
  for (auto& t : readers) t.join();
  EXPECT_EQ(failed, 0);
  EXPECT_GT(answered, reloads);
  EXPECT_GT(refused, 0);
  std::printf("%d reloads (%d refused by config-reload) in %.0f s, %d reads answered\n", reloads, refused, seconds,
              answered.load());
  // The last good file is what runs: calibrate-lag's default shots come from it.
  json last = base;
  last["capture"]["calibration_shots"] = 2;
  ASSERT_TRUE(AtomicWriteFile(env.config, last.dump(2)).ok());
  ASSERT_EQ(c->Call("config-reload")->result, kResultSuccess);
  auto lag = c->Call("calibrate-lag");
  ASSERT_TRUE(lag.ok());
  EXPECT_EQ(lag->arguments["shots"], 2) << lag->text;
  auto st = c->Call("status");
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->arguments["compensate_lag"], false);  // the operator's toggle survived every reload
  env.daemon->Signal(SIGTERM);
  EXPECT_EQ(env.daemon->Wait(), 0);
}

// config-test and config-reload (Kea's staged reload, from rigctl): a bad file is reported with its
// field and keeps the running config; a good one applies in place and names what needs a restart.
TEST(Daemon, ConfigTestAndReloadCommands) {
  Env env("daemon_config_cmds");
  env.daemon->Start();
  auto c = env.daemon->Client();
  auto ok = c->Call("config-test");
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->result, kResultSuccess) << ok->text;
  EXPECT_TRUE(ok->arguments["needs_restart"].empty());
  const std::string good = *ReadFile(env.config);
  json bad = json::parse(good);
  bad["capture"]["spread_limit_ms"] = "five";
  ASSERT_TRUE(AtomicWriteFile(env.config, bad.dump(2)).ok());
  auto t = c->Call("config-test");
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->result, kResultError);
  EXPECT_NE(t->text.find("spread_limit_ms"), std::string::npos) << t->text;
  auto r = c->Call("config-reload");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->result, kResultError);
  EXPECT_NE(r->text.find("running config is kept"), std::string::npos) << r->text;
  EXPECT_NE(r->text.find("spread_limit_ms"), std::string::npos) << r->text;
  EXPECT_EQ(c->Call("status")->result, kResultSuccess);  // still running, on the old config
  // A good file with a change that needs a restart: applied in place, the restart named.
  json changed = json::parse(good);
  changed["storage"]["root"] = (env.dir / "elsewhere").string();
  changed["capture"]["calibration_shots"] = 2;  // reloadable: applies at once
  ASSERT_TRUE(AtomicWriteFile(env.config, changed.dump(2)).ok());
  auto t2 = c->Call("config-test");
  ASSERT_TRUE(t2.ok());
  ASSERT_EQ(t2->result, kResultSuccess) << t2->text;
  EXPECT_EQ(t2->arguments["needs_restart"], json::array({"storage"})) << t2->arguments.dump();
  auto r2 = c->Call("config-reload");
  ASSERT_TRUE(r2.ok());
  EXPECT_EQ(r2->result, kResultSuccess) << r2->text;
  EXPECT_NE(r2->text.find("need a restart"), std::string::npos) << r2->text;
  EXPECT_FALSE(fs::exists(env.dir / "elsewhere"));  // the running storage is not moved
  auto lag = c->Call("calibrate-lag");                // its default shots come from the new snapshot
  ASSERT_TRUE(lag.ok());
  EXPECT_EQ(lag->arguments["shots"], 2) << lag->text;
  env.daemon->Signal(SIGTERM);
  EXPECT_EQ(env.daemon->Wait(), 0);
}

}  // namespace
}  // namespace facerig::rigd
