// rigd SIGKILLed at random points of 50 captures whose timing is flagged (issue #16): after each restart
// every capture keeps the verdict SQLite held when rigd died, none of them turns `complete`, no photo is
// left behind on a card (every photo a body wrote reaches the session tree), every verified file matches
// its sha256, and the database passes PRAGMA integrity_check. (The simulated bodies live inside rigd and
// die with it, so a photo not yet on its card at the kill is never taken; a real body writes its card
// whatever the host does.) A photo that came after its capture's download gave up on it is downloaded
// into that capture, by the next capture's download or by the resume, never taken for a later one.
//
// The timing is flagged on purpose: spread_limit_ms 0.5 under the 1 ms flash ("spread" on every capture
// that was measured), max_release_late_ms 0.05 (late_release:<pos> whenever the host is late by more than
// 50 us), and every fifth capture a body that misses its trigger (no X-sync edge, no photo:
// no_exposure:<pos>). The kill comes after a delay uniform in [0, 1.3 D], D the length of a capture
// measured first, so it lands while firing, while downloading and between captures.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <map>
#include <random>
#include <set>

#include "common/fs/checksum.h"
#include "common/session/store.h"
#include "tests/daemon_process.h"
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

struct Verdict {
  session::CaptureStatus status = session::CaptureStatus::kFiring;
  std::string flags, timing_flags;
  double spread_ms = -1;
  int verified = 0;  // its images verified
};

// What SQLite holds for every subject capture (rigd dead or alive: the store is opened read-only).
std::map<int64_t, Verdict> Verdicts(const fs::path& db) {
  std::map<int64_t, Verdict> out;
  auto store = session::Store::OpenReadOnly(db);
  EXPECT_TRUE(store.ok()) << store.error().ToString();
  if (!store.ok()) return out;
  auto caps = (*store)->CapturesOfSession(1);
  EXPECT_TRUE(caps.ok());
  if (!caps.ok()) return out;
  for (const auto& c : *caps) {
    int verified = 0;
    if (auto imgs = (*store)->ImagesOf(c.id); imgs.ok()) {
      for (const auto& im : *imgs) verified += im.state == session::ImageState::kVerified;
    }
    out[c.id] = {c.status, c.flags, c.timing_flags, c.spread_ms, verified};
  }
  return out;
}

bool Has(const std::string& csv, const std::string& flag) {
  for (const auto& f : session::SplitFlags(csv)) {
    if (f == flag) return true;
  }
  return false;
}

TEST(Crash, FiftyCapturesKilledAtRandomPointsKeepTheirVerdicts) {
  const fs::path dir = testing::TestDir("crash_fifty");
  const fs::path config = testing::WriteSimConfig(
      dir, {{"sim", {{"image_scale", 1.0 / 16}, {"bus_mb_per_s", 2}}},
            {"capture", {{"spread_limit_ms", 0.5}, {"max_release_late_ms", 0.05}, {"file_timeout_ms", 800}}}});
  const fs::path state = dir / "state", db = state / "rigd.sqlite";
  testing::DaemonProcess daemon(config, state);
  daemon.Start();
  {
    auto c = daemon.Client();
    ASSERT_EQ(c->Call("subject-add", {{"subject", "S0500"}, {"consent", "research"}})->result, kResultSuccess);
    ASSERT_EQ(c->Call("preflight")->result, kResultSuccess);
    ASSERT_EQ(c->Call("session-start", {{"subject", "S0500"}})->result, kResultSuccess);
  }
  const auto& protocol = session::FaceScapeProtocol();
  // D: one capture, not killed (with the missed trigger, the longer kind).
  ASSERT_EQ(daemon.Client()->Call("sim-fault", {{"kind", "missed_trigger"}, {"camera", "F03"}})->result,
            kResultSuccess);
  const auto t0 = std::chrono::steady_clock::now();
  auto first = daemon.Client()->Call("capture", {{"expression", protocol[0]}});
  ASSERT_TRUE(first.ok());
  const double d_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(first->arguments.value("status", ""), "flagged") << first->arguments.dump();

  std::mt19937 rng(20261218);
  std::uniform_real_distribution<double> delay_ms(0, 1.3 * d_ms);
  int killed_firing = 0, killed_downloading = 0, killed_between = 0, missed_trigger_captures = 1;
  for (int k = 1; k <= 50; ++k) {
    auto c = daemon.Client();
    if (k % 5 == 0) {
      ASSERT_EQ(c->Call("sim-fault", {{"kind", "missed_trigger"}, {"camera", fmt::format("S{:02d}", k % 38)}})->result,
                kResultSuccess);
      ++missed_trigger_captures;
    }
    const std::string command = k < static_cast<int>(protocol.size()) ? "capture" : "retake";
    std::thread capturer([&c, &command, &protocol, k] {
      (void)c->Call(command, {{"expression", protocol[k % protocol.size()]}});
    });
    std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(delay_ms(rng)));
    daemon.Signal(SIGKILL);
    daemon.Wait();
    capturer.join();

    const std::map<int64_t, Verdict> before = Verdicts(db);
    daemon.Start();  // the resume runs before the socket opens
    const std::map<int64_t, Verdict> after = Verdicts(db);
    ASSERT_EQ(after.size(), before.size());
    bool in_flight = false;
    for (const auto& [id, b] : before) {
      const Verdict& a = after.at(id);
      SCOPED_TRACE(fmt::format("kill {} capture {}: {} {} -> {} {}", k, id, session::CaptureStatusName(b.status),
                               b.flags, session::CaptureStatusName(a.status), a.flags));
      EXPECT_NE(a.status, session::CaptureStatus::kComplete);  // every capture here has its timing flagged
      EXPECT_NE(a.status, session::CaptureStatus::kFiring);
      EXPECT_NE(a.status, session::CaptureStatus::kDownloading);
      if (b.status == CaptureStatus::kFiring) {  // died before its verdict: it must not come back clean
        in_flight = true;
        EXPECT_TRUE(Has(a.flags, "interrupted"));
      } else if (b.status == CaptureStatus::kDownloading) {  // the verdict was durable: it stands as measured
        in_flight = true;
        EXPECT_EQ(a.timing_flags, b.timing_flags);
        EXPECT_EQ(a.spread_ms, b.spread_ms);
        EXPECT_TRUE(Has(a.timing_flags, "spread")) << a.timing_flags;
        for (const auto& f : session::SplitFlags(b.timing_flags)) EXPECT_TRUE(Has(a.flags, f)) << f;
        // Flagged; failed only if no image could be verified (DeriveCaptureStatus): a kill in the few ms
        // between the fired record and the bodies' card writes takes the in-process sim bodies with it.
        EXPECT_EQ(a.status, a.verified == 0 ? session::CaptureStatus::kFailed : session::CaptureStatus::kFlagged);
      } else {  // finished before the kill: untouched by the restart but for its late photos
        EXPECT_EQ(a.status, b.status);
        EXPECT_EQ(a.spread_ms, b.spread_ms);
        // A photo that came after its download had given it up (a loaded host delays the in-process
        // bodies' card writes past capture.file_timeout_ms) is found on the card at restart and taken
        // into its own capture: only such missing:<pos> flags may go, one per image verified since.
        const auto fa = session::SplitFlags(a.flags), fb = session::SplitFlags(b.flags);
        int gone = 0;
        for (const auto& f : fb) {
          if (std::find(fa.begin(), fa.end(), f) != fa.end()) continue;
          EXPECT_EQ(f.rfind("missing:", 0), 0u) << f;
          ++gone;
        }
        for (const auto& f : fa) EXPECT_TRUE(std::find(fb.begin(), fb.end(), f) != fb.end()) << f;
        EXPECT_EQ(a.verified - b.verified, gone);
      }
    }
    if (!in_flight)
      ++killed_between;
    else if (!before.empty() && before.rbegin()->second.status == CaptureStatus::kFiring)
      ++killed_firing;
    else
      ++killed_downloading;
  }
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(), 0);
  // The kills landed in every phase (each bound: a binomial of 50 draws far below its expected count).
  EXPECT_GE(killed_firing, 3);
  EXPECT_GE(killed_downloading, 3);
  EXPECT_GE(killed_between, 3);
  std::printf("kills: %d while firing, %d while downloading, %d between captures (D = %.0f ms)\n", killed_firing,
              killed_downloading, killed_between, d_ms);

  // Nothing lost: every image is in a final state, every verified file is its sha256, and no photo is
  // left on a card. A photo is missing only where none reached a card: the body that missed its trigger,
  // or a body of a capture killed before it had written its card.
  // What the sim put on its cards: serial -> X-sync edge -> card file name (SimWorld::WrittenLogPath).
  std::map<std::string, std::map<int64_t, std::string>> written;
  for (const auto& e : fs::directory_iterator(state / "sim/cards")) {
    std::ifstream in(e.path() / "written.log");
    int64_t open_ns = 0;
    std::string name;
    while (in >> open_ns >> name) written[e.path().filename().string()][open_ns] = name;
  }
  auto store = session::Store::OpenReadOnly(db);
  ASSERT_TRUE(store.ok());
  EXPECT_EQ(*(*store)->IntegrityCheck(), "ok");
  auto caps = (*store)->CapturesOfSession(1);
  ASSERT_TRUE(caps.ok());
  // Every photo a body wrote is verified in the capture of its own exposure (its card file is the one the
  // sim wrote for that X-sync edge); a photo is missing only where none was written: the body that missed
  // its trigger, or one whose in-process body died with rigd before writing it.
  int verified = 0, missing = 0, never_written = 0;
  for (const auto& cap : *caps) {
    auto imgs = (*store)->ImagesOf(cap.id);
    ASSERT_TRUE(imgs.ok());
    for (const auto& im : *imgs) {
      const auto& by_edge = written[im.serial];
      const auto w = im.exposure_ns ? by_edge.find(im.exposure_ns) : by_edge.end();
      if (im.state == ImageState::kVerified) {
        ++verified;
        EXPECT_EQ(*Sha256File(im.path), im.sha256) << im.path;
        if (w != by_edge.end()) {
          EXPECT_EQ(im.card_name, w->second) << "capture " << cap.id << " " << im.position;
        }
      } else {
        EXPECT_EQ(im.state, session::ImageState::kMissing) << cap.id << " " << im.position;
        EXPECT_TRUE(w == by_edge.end()) << "capture " << cap.id << " " << im.position << ": its photo " << w->second
                                        << " was written to the card, and is missing";
        ++missing;
        never_written += im.exposure_ns != 0;
      }
    }
  }
  EXPECT_EQ(verified + missing, static_cast<int>(caps->size()) * 68);
  // (A *.part file is a simulated body's card write cut off when rigd died: no photo.)
  for (const auto& e : fs::directory_iterator(state / "sim/cards")) {
    for (const auto& f : fs::directory_iterator(e.path() / "DCIM/100CANON")) {
      EXPECT_EQ(f.path().extension(), ".part") << f.path() << " was left on the card";
    }
  }
  std::printf(
      "%zu captures, %d images verified, %d missing (%d captures with a missed trigger; %d exposed "
      "photos the in-process bodies never wrote)\n",
      caps->size(), verified, missing, missed_trigger_captures, never_written);
}

}  // namespace
}  // namespace facerig::rigd
