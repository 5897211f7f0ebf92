#include "hw_sim/rig/sim_world.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <mutex>

#include "common/jpeg/jpeg_file.h"

namespace facerig::sim {
namespace {
namespace fs = std::filesystem;

RigSpec LoadRig() {
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  EXPECT_TRUE(r.ok());
  RigSpec rig = ReadRigSpec(*r, true);
  EXPECT_TRUE(r->Finish().ok());
  return rig;
}

class SimWorldTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(FACERIG_BINARY_DIR) / "test-tmp" /
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    opts_.write_ms = 5;
    opts_.image_scale = 1.0 / 32;
  }
  std::unique_ptr<SimWorld> Make() {
    return std::make_unique<SimWorld>(LoadRig(), opts_, dir_, MakePatternSource(opts_.seed));
  }
  fs::path dir_;
  SimOptions opts_;
};

TEST_F(SimWorldTest, ExposesAfterTheBodysLagAndWritesAValidJpeg) {
  auto w = Make();
  w->SetFocus(0, true, NowMono());
  MonoNs r = NowMono();
  w->Release(0, r);
  ExposureEvent ev;
  ASSERT_TRUE(w->WaitExposure(&ev, r + MsToNs(500)));
  EXPECT_EQ(ev.camera, 0);
  // One shot of a body with 3 ms sd: within 5 sd of its lag.
  EXPECT_NEAR(NsToMs(ev.time_ns - r), w->TrueLagMs(0), 5 * w->TrueJitterMs(0));
  // The measured timings of shutter_timing.h, not the rig file's nominal lags (60 and 95 ms).
  EXPECT_NEAR(w->TrueLagMs(0), 55, opts_.unit_lag_spread_ms);
  EXPECT_NEAR(w->TrueLagMs(40), 97, opts_.unit_lag_spread_ms);
  EXPECT_EQ(w->TrueJitterMs(0), 3);
  EXPECT_EQ(w->TrueJitterMs(40), 7);
  auto added = w->WaitFileAdded(0, NowMono() + MsToNs(2000));
  ASSERT_TRUE(added.ok());
  ASSERT_TRUE(added->has_value());
  auto data = w->ReadFile(0, **added);
  ASSERT_TRUE(data.ok());
  auto info = CheckJpeg(*data);
  ASSERT_TRUE(info.ok()) << info.error().ToString();
  EXPECT_EQ(info->exif.body_serial, w->rig().cameras[0].serial);
  EXPECT_EQ(info->width, 272);  // 8688 / 32, rounded
  // Realistic size: 24 MB at full scale, scaled by 1/32^2.
  EXPECT_NEAR(static_cast<double>(data->size()), 24e6 / 1024, 24e6 / 1024 * 0.1);
  auto files = w->ListFiles(0);
  ASSERT_TRUE(files.ok());
  ASSERT_EQ(files->size(), 1u);
  EXPECT_TRUE(w->DeleteFile(0, (*files)[0]).ok());
  EXPECT_TRUE(w->ListFiles(0)->empty());
}

TEST_F(SimWorldTest, SleepingBodyIsSlowerUntilFocusHeld) {
  opts_.sleep_after_s = 0;
  opts_.jitter_ms = 0;
  auto w = Make();
  MonoNs r = NowMono() + MsToNs(1);
  w->Release(3, r);
  ExposureEvent ev;
  ASSERT_TRUE(w->WaitExposure(&ev, r + MsToNs(1000)));
  EXPECT_NEAR(NsToMs(ev.time_ns - r), w->TrueLagMs(3) + opts_.sleep_extra_ms, 0.01);
  w->SetFocus(3, true, NowMono());
  r = NowMono();
  w->Release(3, r);
  ASSERT_TRUE(w->WaitExposure(&ev, r + MsToNs(1000)));
  EXPECT_NEAR(NsToMs(ev.time_ns - r), w->TrueLagMs(3), 0.01);
}

// Shot-to-shot lag of one body: the sample mean and sd of n shots against the model's lag and sd.
// Bounds: the mean of n draws is within 4 sd/sqrt(n); the sample variance of n draws of a Gaussian has
// relative sd sqrt(2/(n-1)), so s/sd is within 1 +- 4 sqrt(1/(2(n-1))) (delta method).
void ExpectLagStatistics(SimWorld& w, int camera, int n) {
  const bool lockup = w.TrueDriveMode(camera) == DriveMode::kMirrorLockup;
  std::vector<double> lags;
  for (int k = 0; k < n; ++k) {
    ExposureEvent ev;
    if (lockup) {  // the raising press: no exposure
      w.Release(camera, NowMono());
      ASSERT_FALSE(w.WaitExposure(&ev, NowMono() + MsToNs(20)));
    }
    MonoNs r = NowMono();
    w.Release(camera, r);
    ASSERT_TRUE(w.WaitExposure(&ev, r + MsToNs(1000)));
    lags.push_back(NsToMs(ev.time_ns - r));
  }
  double mean = 0, var = 0;
  for (double x : lags) mean += x / n;
  for (double x : lags) var += (x - mean) * (x - mean) / (n - 1);
  const double sd = w.TrueJitterMs(camera);
  EXPECT_NEAR(mean, w.TrueLagMs(camera), 4 * sd / std::sqrt(n)) << DriveModeName(w.TrueDriveMode(camera));
  EXPECT_NEAR(std::sqrt(var) / sd, 1.0, 4 * std::sqrt(0.5 / (n - 1))) << DriveModeName(w.TrueDriveMode(camera));
}

TEST_F(SimWorldTest, DriveModesChangeLagAndJitterAsMeasured) {
  auto w = Make();
  w->SetFocus(40, true, NowMono());
  ASSERT_EQ(w->TrueDriveMode(40), DriveMode::kViewfinder);
  const double offset = w->TrueLagMs(40) - 97;  // the unit's own offset, the same in every mode
  ExpectLagStatistics(*w, 40, 40);
  // Mirror lock-up: a press first raises the mirror; lag and spread drop to 66/115 of the
  // viewfinder's (doc-diy.net's 400D).
  ASSERT_TRUE(w->SetSetting(40, "mirrorlockup", "1").ok());
  ASSERT_EQ(w->TrueDriveMode(40), DriveMode::kMirrorLockup);
  EXPECT_NEAR(w->TrueLagMs(40), 97 * 66.0 / 115 + offset, 1e-9);
  EXPECT_NEAR(w->TrueJitterMs(40), 7 * 66.0 / 115, 1e-9);
  ExpectLagStatistics(*w, 40, 40);
  // Live view wins over the lock-up setting: the mirror is up already, every press exposes.
  ASSERT_TRUE(w->SetSetting(40, "viewfinder", "1").ok());
  ASSERT_EQ(w->TrueDriveMode(40), DriveMode::kLiveView);
  EXPECT_NEAR(w->TrueLagMs(40), 97 * 52.0 / 123 + offset, 1e-9);
  ExpectLagStatistics(*w, 40, 40);
}

// Records the light of each frame it is asked for.
class LightProbe : public ImageSource {
 public:
  Result<std::string> Capture(const Shot& shot) override {
    std::lock_guard lock(mu);
    shots.push_back(shot);
    return inner->Capture(shot);
  }
  std::unique_ptr<ImageSource> inner = MakePatternSource(1);
  std::mutex mu;
  std::vector<Shot> shots;
};

TEST_F(SimWorldTest, TheStrobeExposesTheFramesWhoseShutterHoldsIt) {
  auto probe_owner = std::make_unique<LightProbe>();
  LightProbe* probe = probe_owner.get();
  auto w = std::make_unique<SimWorld>(LoadRig(), opts_, dir_, std::move(probe_owner));
  w->SetFocus(0, true, NowMono());
  w->SetFocus(1, true, NowMono());
  ASSERT_TRUE(w->SetSetting(0, "shutterspeed", "1/10").ok());  // open 100 ms
  // Body 1 keeps 1/125 s (8 ms): the strobe 50 ms after it opened misses it.
  MonoNs r = NowMono();
  w->Release(0, r);
  w->Release(1, r);
  ExposureEvent e0, e1;
  ASSERT_TRUE(w->WaitExposure(&e0, r + MsToNs(1000)));
  ASSERT_TRUE(w->WaitExposure(&e1, r + MsToNs(1000)));
  MonoNs later = std::max(e0.time_ns, e1.time_ns);
  SleepUntilMono(later + MsToNs(10));
  MonoNs s = NowMono();
  w->Strobe(s);
  ASSERT_TRUE(w->WaitFileAdded(0, NowMono() + MsToNs(2000))->has_value());
  ASSERT_TRUE(w->WaitFileAdded(1, NowMono() + MsToNs(2000))->has_value());
  std::lock_guard lock(probe->mu);
  ASSERT_EQ(probe->shots.size(), 2u);
  for (const Shot& shot : probe->shots) {
    MonoNs open = shot.camera == e0.camera ? e0.time_ns : e1.time_ns;
    if (shot.camera == 0) {
      EXPECT_EQ(shot.exposure_ns, s);  // the frame shows the subject at the flash
      EXPECT_DOUBLE_EQ(shot.light, 1.0);
    } else {
      EXPECT_EQ(shot.exposure_ns, open);
      EXPECT_DOUBLE_EQ(shot.light, opts_.ambient_light);  // dark: the modelling light only
    }
  }
}

TEST_F(SimWorldTest, FaultsBehaveAsDocumented) {
  auto w = Make();
  const auto& rig = w->rig();
  ASSERT_TRUE(w->Inject({FaultKind::kDisconnect, rig.cameras[1].position}).ok());
  auto st = w->GetStatus(1);
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().code, ErrorCode::kUnavailable);

  ASSERT_TRUE(w->Inject({FaultKind::kWrongSerial, rig.cameras[2].serial}).ok());
  EXPECT_NE(w->GetStatus(2)->serial, rig.cameras[2].serial);

  ASSERT_TRUE(w->Inject({FaultKind::kMissedTrigger, rig.cameras[4].serial, 1}).ok());
  w->Release(4, NowMono());
  ExposureEvent ev;
  EXPECT_FALSE(w->WaitExposure(&ev, NowMono() + MsToNs(300)));
  w->Release(4, NowMono());  // count was 1: the next pulse works
  EXPECT_TRUE(w->WaitExposure(&ev, NowMono() + MsToNs(300)));

  ASSERT_TRUE(w->Inject({FaultKind::kCorruptFile, rig.cameras[5].serial, 1}).ok());
  w->Release(5, NowMono());
  auto added = w->WaitFileAdded(5, NowMono() + MsToNs(2000));
  ASSERT_TRUE(added.ok() && added->has_value());
  auto data = w->ReadFile(5, **added);
  ASSERT_TRUE(data.ok());
  EXPECT_FALSE(CheckJpeg(*data).ok());

  ASSERT_TRUE(w->Inject({FaultKind::kCardFull, rig.cameras[6].serial}).ok());
  EXPECT_EQ(w->GetStatus(6)->card_free_mb, 0);
  EXPECT_FALSE(w->HostDiskFull());
  ASSERT_TRUE(w->Inject({FaultKind::kHostDiskFull, ""}).ok());
  EXPECT_TRUE(w->HostDiskFull());
  EXPECT_FALSE(w->Inject({FaultKind::kHang, "NOPE"}).ok());
  w->ClearFaults();
  EXPECT_TRUE(w->GetStatus(1).ok());
}

TEST_F(SimWorldTest, BusBandwidthIsSharedAndSlowBusSlows) {
  opts_.bus_mb_per_s = 2;  // 2 MB/s: a 23 KB file takes ~12 ms
  auto w = Make();
  w->Release(0, NowMono());
  auto added = w->WaitFileAdded(0, NowMono() + MsToNs(2000));
  ASSERT_TRUE(added.ok() && added->has_value());
  MonoNs t = NowMono();
  auto data = w->ReadFile(0, **added);
  ASSERT_TRUE(data.ok());
  double ms = NsToMs(NowMono() - t);
  EXPECT_GE(ms, data->size() / 2e6 * 1e3 * 0.95);
  ASSERT_TRUE(w->Inject({FaultKind::kSlowBus, w->rig().cameras[0].serial, 1, 0.25}).ok());
  t = NowMono();
  ASSERT_TRUE(w->ReadFile(0, **added).ok());
  EXPECT_GE(NsToMs(NowMono() - t), 4 * data->size() / 2e6 * 1e3 * 0.95);
}

TEST_F(SimWorldTest, AFileStreamsPieceByPieceAtTheBussTime) {
  opts_.image_scale = 0.25;  // a frontal file of about 1.5 MB: several 256 KiB pieces
  opts_.bus_mb_per_s = 50;
  auto w = Make();
  w->Release(0, NowMono());
  auto added = w->WaitFileAdded(0, NowMono() + MsToNs(5000));
  ASSERT_TRUE(added.ok() && added->has_value());
  auto whole = w->ReadFile(0, **added);
  ASSERT_TRUE(whole.ok());
  std::string streamed;
  std::vector<double> at_ms;  // when each piece arrived
  const MonoNs t0 = NowMono();
  ASSERT_TRUE(w->ReadFileTo(0, **added, [&](std::string_view piece) {
                 streamed.append(piece);
                 at_ms.push_back(NsToMs(NowMono() - t0));
                 return OkStatus();
               }).ok());
  EXPECT_EQ(streamed, *whole);
  const size_t kPiece = 256 * 1024;
  ASSERT_EQ(at_ms.size(), (whole->size() + kPiece - 1) / kPiece);
  // Piece k arrives once its bytes have crossed the bus, not all at the end.
  for (size_t k = 0; k < at_ms.size(); ++k) {
    EXPECT_GE(at_ms[k], static_cast<double>(std::min(whole->size(), (k + 1) * kPiece)) / 50e6 * 1e3 * 0.99) << k;
  }
  EXPECT_LT(at_ms.front(), at_ms.back());
  // The host's refusal ends the transfer with its error.
  int calls = 0;
  Status st = w->ReadFileTo(0, **added, [&](std::string_view) {
    ++calls;
    return Status(MakeError(ErrorCode::kResourceExhausted, "disk full"));
  });
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().code, ErrorCode::kResourceExhausted);
  EXPECT_EQ(calls, 1);
}

TEST_F(SimWorldTest, CardsPersistAcrossRestart) {
  {
    auto w = Make();
    w->Release(7, NowMono());
    ASSERT_TRUE(w->WaitFileAdded(7, NowMono() + MsToNs(2000))->has_value());
  }
  auto w = Make();
  auto files = w->ListFiles(7);
  ASSERT_TRUE(files.ok());
  ASSERT_EQ(files->size(), 1u);
  w->Release(7, NowMono());
  auto added = w->WaitFileAdded(7, NowMono() + MsToNs(2000));
  ASSERT_TRUE(added->has_value());
  EXPECT_NE((*added)->name, (*files)[0].name);  // the shutter count continued
}

}  // namespace
}  // namespace facerig::sim
