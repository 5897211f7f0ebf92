// Every sim fault kind gives a clear error and a flagged capture or camera, and loses nothing captured
// before it.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <atomic>
#include <thread>

#include "common/db/sqlite.h"
#include "common/fs/checksum.h"
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;
using sim::FaultKind;

bool Has(const std::vector<std::string>& v, const std::string& x) { return std::find(v.begin(), v.end(), x) != v.end(); }
std::string Joined(const std::vector<std::string>& v) { return fmt::format("{}", fmt::join(v, " | ")); }

class FaultsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    rig_ = std::make_unique<testing::SimRig>("faults");
    ASSERT_TRUE(rig_->controller->Preflight().ok);
    ASSERT_TRUE(rig_->controller->CalibrateLag(2).ok());
    rig_->StartSubject("S0200");
    auto first = rig_->controller->Capture("neutral", false);
    ASSERT_TRUE(first.ok());
    // The baseline must have every image verified; a host stall on this shared 2-core machine can flag
    // its timing (spread, late release, slow bus), which is not what these tests are about.
    ASSERT_EQ(first->verified, first->expected) << Joined(first->flags);
    for (const auto& f : first->flags) {
      ASSERT_TRUE(f.rfind("spread", 0) == 0 || f.rfind("late_release", 0) == 0 || f.rfind("slow_bus", 0) == 0)
          << Joined(first->flags);
    }
    baseline_ = *rig_->store->ImagesOf(first->capture_id);
  }
  // Everything captured before the fault is still verified, on disk, with its checksum.
  void ExpectBaselineIntact() {
    for (const auto& im : baseline_) {
      auto now = rig_->store->ImagesOf(im.capture_id);
      ASSERT_TRUE(now.ok());
      EXPECT_EQ((*now)[im.camera_index].state, ImageState::kVerified);
      EXPECT_EQ(*Sha256File(im.path), im.sha256);
    }
  }
  Result<CaptureReport> CaptureWith(const sim::Fault& f, const std::string& expression) {
    EXPECT_TRUE(rig_->world()->Inject(f).ok());
    auto r = rig_->controller->Capture(expression, false);
    rig_->world()->ClearFaults();
    return r;
  }
  const CameraSpec& Cam(const std::string& pos) { return *rig_->config.rig.Find(pos); }
  std::unique_ptr<testing::SimRig> rig_;
  std::vector<ImageRow> baseline_;
};

TEST_F(FaultsTest, Disconnect) {
  ASSERT_TRUE(rig_->world()->Inject({FaultKind::kDisconnect, "F03"}).ok());
  PreflightReport pre = rig_->controller->Preflight();
  EXPECT_FALSE(pre.ok);
  ASSERT_FALSE(pre.problems.empty());
  EXPECT_EQ(pre.problems[0].camera, "F03");
  EXPECT_NE(pre.problems[0].problem.find("disconnected"), std::string::npos) << pre.problems[0].problem;
  rig_->world()->ClearFaults();
  auto r = CaptureWith({FaultKind::kDisconnect, "F03"}, "smile");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, CaptureStatus::kFlagged);
  EXPECT_TRUE(Has(r->flags, "no_exposure:F03")) << Joined(r->flags);
  EXPECT_EQ(r->verified, 67);
  ExpectBaselineIntact();
}

TEST_F(FaultsTest, Hang) {
  auto r = CaptureWith({FaultKind::kHang, "S05"}, "smile");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, CaptureStatus::kFlagged);
  EXPECT_TRUE(Has(r->flags, "failed:S05")) << Joined(r->flags);
  EXPECT_NE(Joined(r->errors).find("did not answer"), std::string::npos) << Joined(r->errors);
  EXPECT_EQ(r->verified, 67);
  // The file is still on the hung body's card and its image stays 'expected': once the body answers
  // again, Resume() (what a restart runs) finds the unclaimed card file and verifies it.
  EXPECT_FALSE(fs::is_empty(rig_->world()->CardPath(Cam("S05").index)));
  auto imgs = *rig_->store->ImagesOf(r->capture_id);
  EXPECT_EQ(imgs[Cam("S05").index].state, ImageState::kExpected);
  auto resumed = rig_->downloader->Resume();
  ASSERT_TRUE(resumed.ok()) << resumed.error().ToString();
  imgs = *rig_->store->ImagesOf(r->capture_id);
  EXPECT_EQ(imgs[Cam("S05").index].state, ImageState::kVerified) << imgs[Cam("S05").index].error;
  EXPECT_EQ(rig_->store->GetCapture(r->capture_id)->status, CaptureStatus::kComplete);
  EXPECT_TRUE(fs::is_empty(rig_->world()->CardPath(Cam("S05").index)));
  ExpectBaselineIntact();
}

// The USB recovery ladder during a capture: a body whose hang a USB reset cures is back for this very
// capture (nothing to resume); one that needs its hub port power-cycled too; one that neither cures is
// quarantined and named in pre-flight (the Hang case above), and its image stays resumable.
TEST_F(FaultsTest, HangCuredByAUsbReset) {
  sim::Fault f{FaultKind::kHang, "S05"};
  f.cure = sim::Cure::kReset;
  auto r = CaptureWith(f, "smile");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->verified, 68) << Joined(r->errors);
  EXPECT_FALSE(Has(r->flags, "failed:S05")) << Joined(r->flags);
  EXPECT_EQ(rig_->world()->UsbResets(Cam("S05").index), 1);
  EXPECT_EQ(rig_->world()->UsbPowerCycles(Cam("S05").index), 0);
  auto ev = *rig_->store->RecentEvents(20);
  EXPECT_TRUE(std::any_of(ev.begin(), ev.end(), [](auto& e) { return e.kind == "usb_recovered" && e.camera == "S05"; }));
  ExpectBaselineIntact();
}

TEST_F(FaultsTest, HangCuredByAPowerCycleOfItsHubPort) {
  sim::Fault f{FaultKind::kHang, "F07"};
  f.cure = sim::Cure::kPowerCycle;
  auto r = CaptureWith(f, "smile");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->verified, 68) << Joined(r->errors);
  EXPECT_EQ(rig_->world()->UsbResets(Cam("F07").index), 1);  // the reset came first and did not help
  EXPECT_EQ(rig_->world()->UsbPowerCycles(Cam("F07").index), 1);
  EXPECT_EQ(rig_->hw->cameras[Cam("F07").index]->Snapshot().state, CameraState::kReady);
  ExpectBaselineIntact();
}

TEST_F(FaultsTest, AnIncurableHangIsQuarantinedAndNamedInPreflight) {
  ASSERT_TRUE(rig_->world()->Inject({FaultKind::kHang, "S11"}).ok());
  auto r = rig_->controller->Capture("smile", false);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->verified, 67);
  EXPECT_EQ(rig_->hw->cameras[Cam("S11").index]->Snapshot().state, CameraState::kQuarantined);
  EXPECT_EQ(rig_->world()->UsbPowerCycles(Cam("S11").index), 1);
  PreflightReport pre = rig_->controller->Preflight();
  EXPECT_FALSE(pre.ok);
  bool named = false;
  for (const auto& p : pre.problems) named |= p.camera == "S11" && p.problem.rfind("quarantined", 0) == 0;
  EXPECT_TRUE(named) << pre.ToJson().dump();
  EXPECT_EQ(rig_->world()->UsbPowerCycles(Cam("S11").index), 1);  // the ladder is not climbed again
  // Fixed by hand: pre-flight finds it answering and it is back; its image is resumed.
  rig_->world()->ClearFaults();
  EXPECT_TRUE(rig_->controller->Preflight().ok);
  EXPECT_EQ(rig_->hw->cameras[Cam("S11").index]->Snapshot().state, CameraState::kReady);
  ASSERT_TRUE(rig_->downloader->Resume().ok());
  EXPECT_EQ((*rig_->store->ImagesOf(r->capture_id))[Cam("S11").index].state, ImageState::kVerified);
  ExpectBaselineIntact();
}

// A restart between an image's 'verified' and its card delete (SIGKILL, power loss) leaves the file
// on the card. Resume deletes it once the image is verified, and only then: F05 is put back as a
// verified image left on its card; F06's copy on disk was written but not yet verified.
TEST_F(FaultsTest, RestartBetweenVerifyAndCardDelete) {
  auto r = rig_->controller->Capture("smile", false);
  ASSERT_TRUE(r.ok());
  auto imgs = *rig_->store->ImagesOf(r->capture_id);
  const ImageRow& left = imgs[Cam("F05").index];
  const ImageRow& pending = imgs[Cam("F06").index];
  ASSERT_EQ(left.state, ImageState::kVerified);
  ASSERT_FALSE(left.card_name.empty());
  const fs::path on_card = rig_->world()->CardPath(Cam("F05").index) / left.card_name;
  ASSERT_TRUE(fs::is_empty(rig_->world()->CardPath(Cam("F05").index)));
  fs::copy_file(left.path, on_card);
  {  // ... and, as the crash left it, the journal has not recorded the delete.
    auto db = Database::Open(rig_->config.storage.database);
    ASSERT_TRUE(db.ok());
    auto st = db->Prepare("UPDATE images SET card_deleted = 0 WHERE id = ?");
    ASSERT_TRUE(st.ok());
    st->Bind(1, left.id);
    ASSERT_TRUE(st->Run().ok());
  }
  // The other camera's card keeps its file too, as it would before its read-back verification.
  const fs::path pending_card = rig_->world()->CardPath(Cam("F06").index) / pending.card_name;
  fs::copy_file(pending.path, pending_card);
  ASSERT_TRUE(rig_->store->SetImageState(pending.id, ImageState::kDownloaded).ok());
  // A file on the card that no image of this capture took is not touched.
  const fs::path stranger = rig_->world()->CardPath(Cam("F05").index) / "IMG_9999.JPG";
  fs::copy_file(left.path, stranger);
  auto resumed = rig_->downloader->Resume();
  ASSERT_TRUE(resumed.ok()) << resumed.error().ToString();
  EXPECT_FALSE(fs::exists(on_card));
  EXPECT_FALSE(fs::exists(pending_card));
  EXPECT_TRUE(fs::exists(stranger));
  imgs = *rig_->store->ImagesOf(r->capture_id);
  EXPECT_EQ(imgs[Cam("F06").index].state, ImageState::kVerified);
  EXPECT_EQ(*Sha256File(imgs[Cam("F05").index].path), left.sha256);  // the host copy is untouched
  fs::remove(stranger);
  ExpectBaselineIntact();
}

// The trigger's verdict is stored before the download: a capture flagged for its timing stays flagged
// with the same spread and flags when a restart's Resume finishes its download (it used to be rebuilt
// from the image states alone and come out 'complete').
TEST(TimingVerdict, SurvivesAResumeOfTheDownload) {
  // A 0.5 ms limit under the 1 ms flash: every capture is flagged "spread" for its timing alone.
  testing::SimRig rig("verdict", {{"capture", {{"spread_limit_ms", 0.5}}}});
  ASSERT_TRUE(rig.controller->Preflight().ok);
  ASSERT_TRUE(rig.controller->CalibrateLag(2).ok());
  rig.StartSubject("S0210");
  ASSERT_TRUE(rig.world()->Inject({FaultKind::kHang, "S05"}).ok());  // S05's download is left to the resume
  auto r = rig.controller->Capture("neutral", false);
  rig.world()->ClearFaults();
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->status, CaptureStatus::kFlagged);
  ASSERT_EQ(r->flags.at(0), "spread") << Joined(r->flags);
  auto before = *rig.store->GetCapture(r->capture_id);
  EXPECT_EQ(before.timing_flags.rfind("spread", 0), 0u) << before.timing_flags;
  EXPECT_EQ(before.sync, "flash_window");
  EXPECT_GT(before.flash_ns, 0);
  // rigd dies before the download ends: the capture row is as the trigger left it.
  ASSERT_TRUE(rig.store->FinishCapture(r->capture_id, CaptureStatus::kDownloading, before.spread_ms, "").ok());
  ASSERT_TRUE(rig.downloader->Resume().ok());
  auto after = *rig.store->GetCapture(r->capture_id);
  EXPECT_EQ((*rig.store->ImagesOf(r->capture_id))[rig.config.rig.Find("S05")->index].state, ImageState::kVerified);
  EXPECT_EQ(after.status, CaptureStatus::kFlagged);  // not 'complete': the timing was over the limit
  EXPECT_EQ(after.spread_ms, before.spread_ms);
  EXPECT_EQ(after.flags, before.timing_flags);  // every image verified now: the timing flags are what is left
}

TEST_F(FaultsTest, CorruptFile) {
  auto r = CaptureWith({FaultKind::kCorruptFile, "F10", 1}, "smile");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, CaptureStatus::kFlagged);
  EXPECT_TRUE(Has(r->flags, "corrupt:F10")) << Joined(r->flags);
  EXPECT_NE(Joined(r->errors).find("EOI"), std::string::npos) << Joined(r->errors);
  EXPECT_TRUE(fs::exists(fs::path(r->folder) / fmt::format("F10_{}.jpg.corrupt", Cam("F10").serial)));
  // Its pieces were written while they streamed in, but a copy that failed its check is never committed
  // and leaves no temporary file.
  EXPECT_FALSE(fs::exists(fs::path(r->folder) / fmt::format("F10_{}.jpg", Cam("F10").serial)));
  for (const auto& e : fs::directory_iterator(r->folder)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
  }
  ExpectBaselineIntact();
}

TEST_F(FaultsTest, MissedTrigger) {
  auto r = CaptureWith({FaultKind::kMissedTrigger, "S20", 1}, "smile");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, CaptureStatus::kFlagged);
  EXPECT_TRUE(Has(r->flags, "no_exposure:S20")) << Joined(r->flags);
  EXPECT_TRUE(Has(r->flags, "missing:S20")) << Joined(r->flags);
  ExpectBaselineIntact();
}

// A body's photo that comes after capture.file_timeout_ms (a slow card: sim fault slow_card) is that
// exposure's: it is downloaded into its own capture when it comes, not taken for the next capture's,
// whose own photo is downloaded as usual (before, the next capture took it and left its own on the card).
class LatePhotoTest : public FaultsTest {
 protected:
  // A capture of `expression` whose F05 photo lands 1.5 s after the fixture's 3 s file timeout; returns
  // once that photo is on F05's card.
  CaptureReport CaptureWithALatePhoto(const std::string& expression) {
    sim::Fault slow{FaultKind::kSlowCard, "F05"};
    slow.delay_ms = rig_->config.capture.file_timeout_ms + 1500;
    auto r = CaptureWith(slow, expression);
    EXPECT_TRUE(r.ok());
    EXPECT_EQ(r->status, CaptureStatus::kFlagged);
    EXPECT_TRUE(Has(r->flags, "missing:F05")) << Joined(r->flags);
    for (int i = 0; i < 100 && rig_->world()->ListFiles(Cam("F05").index)->empty(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    EXPECT_EQ(rig_->world()->ListFiles(Cam("F05").index)->size(), 1u);
    return *r;
  }
  // The late capture now holds F05's photo of its own shot (the shot number in the card name is F04's of
  // that capture), its missing flag is gone and its status and expression's follow.
  void ExpectAdopted(const CaptureReport& late) {
    auto imgs = *rig_->store->ImagesOf(late.capture_id);
    const ImageRow& f05 = imgs[Cam("F05").index];
    EXPECT_EQ(f05.state, ImageState::kVerified) << f05.error;
    EXPECT_EQ(f05.card_name, imgs[Cam("F04").index].card_name);
    EXPECT_EQ(*Sha256File(f05.path), f05.sha256);
    EXPECT_TRUE(f05.card_deleted);
    auto cap = *rig_->store->GetCapture(late.capture_id);
    EXPECT_EQ(cap.flags.find("missing:F05"), std::string::npos) << cap.flags;
    int verified = 0;
    for (const auto& im : imgs) verified += im.state == ImageState::kVerified;
    EXPECT_EQ(verified, late.expected);
    EXPECT_EQ(cap.status, session::DeriveCaptureStatus(verified, late.expected, session::SplitFlags(cap.flags)));
    auto exprs = *rig_->store->Expressions(cap.session_id);
    for (const auto& e : exprs) {
      if (e.name == late.expression) {
        EXPECT_EQ(e.status, cap.status == CaptureStatus::kComplete ? session::ExpressionStatus::kDone
                                                                   : session::ExpressionStatus::kFlagged);
      }
    }
    bool logged = false;
    auto events = rig_->store->RecentEvents(200);
    ASSERT_TRUE(events.ok());
    for (const auto& e : *events) {
      logged |= e.kind == "late_file" && e.camera == "F05" && e.capture_id == late.capture_id;
    }
    EXPECT_TRUE(logged);
  }
};

TEST_F(LatePhotoTest, GoesToItsOwnCaptureNotTheNext) {
  const CaptureReport late = CaptureWithALatePhoto("smile");
  auto next = rig_->controller->Capture("mouth_stretch", false);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(next->verified, next->expected) << Joined(next->flags);
  ASSERT_EQ(next->late_files.size(), 1u);
  EXPECT_EQ(next->late_files[0].capture_id, late.capture_id);
  ExpectAdopted(late);
  auto imgs = *rig_->store->ImagesOf(next->capture_id);
  EXPECT_EQ(imgs[Cam("F05").index].card_name, imgs[Cam("F04").index].card_name);  // its own shot
  EXPECT_FALSE(Has(next->flags, "extra:F05")) << Joined(next->flags);
  EXPECT_TRUE(rig_->world()->ListFiles(Cam("F05").index)->empty());  // nothing left on the card
  ExpectBaselineIntact();
}

TEST_F(LatePhotoTest, FoundOnTheCardAtRestartGoesToItsOwnCapture) {
  const CaptureReport late = CaptureWithALatePhoto("smile");
  rig_->Reopen();  // rigd restarted after the photo came
  auto resumed = rig_->downloader->Resume();
  ASSERT_TRUE(resumed.ok()) << resumed.error().ToString();
  EXPECT_EQ(*resumed, std::vector<int64_t>{late.capture_id});
  ExpectAdopted(late);
  EXPECT_TRUE(rig_->world()->ListFiles(Cam("F05").index)->empty());
  // An exposure whose photo never came stays missing, and the next capture's photo is its own.
  auto next = rig_->controller->Capture("mouth_stretch", false);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(next->verified, next->expected) << Joined(next->flags);
  EXPECT_TRUE(next->late_files.empty());
  ExpectBaselineIntact();
}

TEST_F(FaultsTest, CardFull) {
  ASSERT_TRUE(rig_->world()->Inject({FaultKind::kCardFull, "F12"}).ok());
  PreflightReport pre = rig_->controller->Preflight();
  EXPECT_FALSE(pre.ok);
  ASSERT_EQ(pre.problems.size(), 1u);
  EXPECT_EQ(pre.problems[0].camera, "F12");
  EXPECT_NE(pre.problems[0].problem.find("card has 0 MB free"), std::string::npos);
  auto r = rig_->controller->Capture("smile", false);
  rig_->world()->ClearFaults();
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(Has(r->flags, "missing:F12")) << Joined(r->flags);
  ExpectBaselineIntact();
}

TEST_F(FaultsTest, HostDiskFull) {
  auto r = CaptureWith({FaultKind::kHostDiskFull, ""}, "smile");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kResourceExhausted);
  EXPECT_NE(r.error().message.find("host disk full"), std::string::npos);
  EXPECT_EQ(rig_->world()->ExposuresEmitted() % 68, 0);  // nothing was fired
  ASSERT_TRUE(rig_->world()->Inject({FaultKind::kHostDiskFull, ""}).ok());
  PreflightReport pre = rig_->controller->Preflight();
  EXPECT_FALSE(pre.ok);
  EXPECT_EQ(pre.problems.at(0).camera, "");
  rig_->world()->ClearFaults();
  ExpectBaselineIntact();
  EXPECT_TRUE(rig_->controller->Capture("smile", false).ok());  // and it recovers
}

TEST_F(FaultsTest, SlowBus) {
  auto r = CaptureWith({FaultKind::kSlowBus, "F00", 1, 0.01}, "smile");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->verified, 68);  // slow, but everything arrives
  int bus = Cam("F00").usb_bus;
  EXPECT_TRUE(Has(r->flags, fmt::format("slow_bus:{}", bus))) << Joined(r->flags);
  EXPECT_NE(rig_->hw->cameras[0]->Snapshot().last_error.find("slow USB transfer"), std::string::npos);
  ExpectBaselineIntact();
}

// A host whose every core is busy (4 spinning threads per core, at the daemon's priority) makes every
// transfer slower in wall time: the threads that wait on the bus wait for a CPU after each wake-up.
// slow_bus is judged from the transfers' own time and against the other buses, so healthy buses are
// not flagged; the slow bus above still is. Its own rig at 1/8 image scale: a transfer takes ~10 ms
// there, as a real one takes about a second, so that a few ms of scheduling noise on the sim's shared
// lock is not most of it (at the fixture's 1/32 a transfer is ~1 ms).
TEST(BusJudgement, ABusyHostIsNotASlowBus) {
  // (The sim bodies encode their larger images on the busy host too: more time for the files.)
  testing::SimRig rig("faults_busy_host",
                      {{"sim", {{"image_scale", 1.0 / 8}}}, {"capture", {{"file_timeout_ms", 20000}}}});
  ASSERT_TRUE(rig.controller->Preflight().ok);
  rig.StartSubject("S0201");
  std::atomic<bool> stop{false};
  std::vector<std::thread> hogs;
  for (unsigned i = 0; i < 4 * std::max(1u, std::thread::hardware_concurrency()); ++i) {
    hogs.emplace_back([&] {
      while (!stop) {
      }
    });
  }
  std::vector<std::string> slow;
  for (const char* e : {"neutral", "smile", "mouth_stretch"}) {
    auto r = rig.controller->Capture(e, false);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->verified, 68) << Joined(r->flags) << " / " << Joined(r->errors);
    for (const auto& f : r->flags) {
      if (f.rfind("slow_bus", 0) == 0) slow.push_back(f);
    }
  }
  stop = true;
  for (auto& h : hogs) h.join();
  EXPECT_TRUE(slow.empty()) << Joined(slow);
}

TEST_F(FaultsTest, WrongSerial) {
  ASSERT_TRUE(rig_->world()->Inject({FaultKind::kWrongSerial, "F15"}).ok());
  for (auto& w : rig_->hw->cameras) (void)w->Connect();  // a replug: every body re-identifies
  PreflightReport pre = rig_->controller->Preflight();
  EXPECT_FALSE(pre.ok);
  ASSERT_EQ(pre.problems.size(), 1u);
  EXPECT_EQ(pre.problems[0].camera, "F15");
  EXPECT_NE(pre.problems[0].problem.find("expected " + Cam("F15").serial), std::string::npos);
  auto r = rig_->controller->Capture("smile", false);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(Has(r->flags, "failed:F15")) << Joined(r->flags);
  EXPECT_EQ(r->verified, 67);
  rig_->world()->ClearFaults();
  ExpectBaselineIntact();
}

// Not a fault but a cost: a rig whose buses carry unequal bytes per capture is told which bus to
// unload. The shipped rig is even (98 %); moving four frontal bodies (of buses 2-5) onto bus 1 is not.
TEST(UsbBalanceAdvice, PreflightNamesTheBusiestBusOfAnUnevenRig) {
  testing::SimRig rig("usb-balance");
  PreflightReport even = rig.controller->Preflight();
  EXPECT_TRUE(even.ok);
  EXPECT_TRUE(even.advice.empty()) << Joined(even.advice);
  DaemonConfig uneven = rig.config;
  for (const char* pos : {"F01", "F02", "F03", "F04"}) {
    for (CameraSpec& c : uneven.rig.cameras) {
      if (c.position == pos) c.usb_bus = 1;
    }
  }
  // Bus 1 now carries 132 + 4 x 24 = 228 MB of 1062: 132.75 / 228 = 58 % at best.
  CaptureController ctl(uneven, rig.hw.get(), rig.store.get(), rig.downloader.get(), nullptr);
  PreflightReport r = ctl.Preflight();
  EXPECT_TRUE(r.ok);  // advice, not a problem: the session can go on
  ASSERT_EQ(r.advice.size(), 1u);
  EXPECT_NE(r.advice[0].find("USB bus 1 carries 228 MB per capture (12 bodies)"), std::string::npos) << r.advice[0];
  EXPECT_NE(r.advice[0].find("at most 58 %"), std::string::npos) << r.advice[0];
  EXPECT_NE(r.advice[0].find("preflight.min_usb_balance"), std::string::npos) << r.advice[0];
  EXPECT_EQ(r.ToJson()["advice"].size(), 1u);
}

// A drive mode rigd has no libgphoto2 settings for (mirror lock-up has no default: a custom function on
// Canon bodies) is a pre-flight problem that names the option, not a silent no-op; the shipped defaults
// set only keys real bodies have.
TEST(DriveModeSettings, AModeWithoutSettingsIsAPreflightProblemNamingTheOption) {
  const DaemonConfig defaults;
  EXPECT_EQ(defaults.capture.drive_mode_settings.count("mirror_lockup"), 0u);
  EXPECT_EQ(defaults.capture.drive_mode_settings.at("viewfinder"),
            (std::map<std::string, std::string>{{"viewfinder", "0"}}));
  testing::SimRig rig(
      "drive-mode-unset",
      {{"capture", {{"drive_mode", "mirror_lockup"}, {"drive_mode_settings", {{"mirror_lockup", nullptr}}}}}});
  PreflightReport r = rig.controller->Preflight();
  EXPECT_FALSE(r.ok);
  ASSERT_EQ(r.problems.size(), 1u) << r.ToJson().dump();
  EXPECT_EQ(r.problems[0].camera, "");
  EXPECT_NE(r.problems[0].problem.find("drive mode mirror_lockup has no libgphoto2 settings"), std::string::npos);
  EXPECT_NE(r.problems[0].fix.find("capture.drive_mode_settings.mirror_lockup"), std::string::npos);
}

}  // namespace
}  // namespace facerig::rigd
