#include "rigd/camera/camera_worker.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "hw_sim/rig/sim_world.h"
#include "rigd/sim/sim_backend.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

struct SimRig {
  SimRig() {
    auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
    rig = ReadRigSpec(*r, true);
    fs::path dir = fs::path(FACERIG_BINARY_DIR) / "test-tmp/camera_worker";
    fs::remove_all(dir);
    sim::SimOptions o;
    o.write_ms = 5;
    o.image_scale = 1.0 / 32;
    world = std::make_unique<sim::SimWorld>(rig, o, dir, sim::MakePatternSource(1));
  }
  std::unique_ptr<CameraWorker> Worker(int i) {
    auto cam = MakeSimCamera(rig.cameras[i], world.get());
    EXPECT_TRUE(cam.ok());
    return std::make_unique<CameraWorker>(rig.cameras[i], std::move(cam).value(), true);
  }
  RigSpec rig;
  std::unique_ptr<sim::SimWorld> world;
};

TEST(CameraWorker, ConnectsAndRefusesAWrongSerial) {
  SimRig s;
  auto w0 = s.Worker(0);
  ASSERT_TRUE(w0->Connect().ok());
  EXPECT_EQ(w0->Snapshot().state, CameraState::kReady);
  EXPECT_EQ(w0->Snapshot().identity.serial, s.rig.cameras[0].serial);
  auto st = w0->RefreshStatus();
  ASSERT_TRUE(st.ok());
  EXPECT_GT(st->battery_percent, 50);
  EXPECT_EQ(st->settings.at("iso"), "100");

  ASSERT_TRUE(s.world->Inject({sim::FaultKind::kWrongSerial, s.rig.cameras[1].position}).ok());
  auto w1 = s.Worker(1);
  Status c = w1->Connect();
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.error().code, ErrorCode::kFailedPrecondition);
  EXPECT_NE(c.error().message.find("expected " + s.rig.cameras[1].serial), std::string::npos) << c.error().message;
  EXPECT_EQ(w1->Snapshot().state, CameraState::kRefused);
}

TEST(CameraWorker, DisconnectTakesTheBodyOffline) {
  SimRig s;
  auto w = s.Worker(2);
  ASSERT_TRUE(w->Connect().ok());
  ASSERT_TRUE(s.world->Inject({sim::FaultKind::kDisconnect, s.rig.cameras[2].serial}).ok());
  auto st = w->RefreshStatus();
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(w->Snapshot().state, CameraState::kOffline);
  EXPECT_NE(w->Snapshot().last_error.find("disconnected"), std::string::npos);
  s.world->ClearFaults();
  EXPECT_TRUE(w->RefreshStatus().ok());  // reconnects on the next use
  EXPECT_TRUE(w->ready());
}

TEST(SimCamera, NeedsAWorldAndABodyOfIt) {
  CameraSpec spec;
  EXPECT_FALSE(MakeSimCamera(spec, nullptr).ok());
  SimRig s;
  spec.index = 68;
  EXPECT_FALSE(MakeSimCamera(spec, s.world.get()).ok());
}

}  // namespace
}  // namespace facerig::rigd
