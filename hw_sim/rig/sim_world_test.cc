#include "hw_sim/rig/sim_world.h"

#include <gtest/gtest.h>

#include <filesystem>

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
  EXPECT_NEAR(NsToMs(ev.time_ns - r), w->TrueLagMs(0), 0.5);  // jitter sd 0.08 ms
  EXPECT_NEAR(w->TrueLagMs(0), 60, opts_.unit_lag_spread_ms);
  EXPECT_NEAR(w->TrueLagMs(40), 95, opts_.unit_lag_spread_ms);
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
