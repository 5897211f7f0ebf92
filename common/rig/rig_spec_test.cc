#include "common/rig/rig_spec.h"

#include <gtest/gtest.h>

#include "common/rig/line_plan.h"

namespace facerig {
namespace {

TEST(RigSpecTest, ShippedConfigsDescribeTheFaceScapeRig) {
  for (const char* name : {"rig.json"}) {
    auto r = ConfigReader::Load(std::string(FACERIG_SOURCE_DIR) + "/config/" + name);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    RigSpec spec = ReadRigSpec(*r, /*require_gpio=*/true);
    ASSERT_TRUE(r->Finish().ok()) << r->Finish().error().ToString();
    ASSERT_EQ(spec.cameras.size(), 68u);
    int frontal = 0;
    for (auto& c : spec.cameras) frontal += spec.ModelOf(c).width_px > 8000;
    EXPECT_EQ(frontal, 30);
    std::vector<std::optional<GpioLine>> release;
    for (auto& c : spec.cameras) release.push_back(c.release);
    EXPECT_GE(PlanLineRequests(release).size(), 2u);  // 68 lines never fit one bulk request
    // The eight buses carry alike: 30 x 24 MB + 38 x 9 MB = 1062 MB over 8 buses is 132.75 MB each; whole
    // bodies allow no better than 135 on the busiest (4 x 24 + 4 x 9 = 132 six times, 3 x 24 + 7 x 9 = 135
    // twice), i.e. 132.75 / 135 = 98.3 % of the aggregate.
    auto loads = UsbBusLoads(spec);
    ASSERT_EQ(loads.size(), 8u);
    EXPECT_NEAR(UsbBalance(loads), 132.75 / 135, 1e-9);
  }
}

TEST(RigSpecTest, UsbBalanceIsMeanOverBusiestLoad) {
  RigSpec rig;
  rig.models["big"] = CameraModel{"big", 10, 10, 24.0};
  rig.models["small"] = CameraModel{"small", 10, 10, 9.0};
  auto add = [&](const char* model, int bus) {
    CameraSpec c;
    c.model = model;
    c.usb_bus = bus;
    rig.cameras.push_back(c);
  };
  add("big", 1);
  add("big", 1);
  add("small", 2);
  add("small", 3);
  auto loads = UsbBusLoads(rig);
  ASSERT_EQ(loads.size(), 3u);
  EXPECT_EQ(loads[0].bus, 1);
  EXPECT_EQ(loads[0].cameras, 2);
  EXPECT_DOUBLE_EQ(loads[0].mb, 48);
  EXPECT_DOUBLE_EQ(loads[2].mb, 9);
  EXPECT_NEAR(UsbBalance(loads), (48.0 + 9 + 9) / 3 / 48, 1e-12);
  EXPECT_DOUBLE_EQ(UsbBalance({}), 1.0);
}

TEST(RigSpecTest, RejectsDuplicatesAndImpossibleWiring) {
  const char* text = R"({
    "models": {"M": {"width_px": 100, "height_px": 80, "jpeg_mb": 1, "nominal_lag_ms": 60}},
    "gpio": {"chips": [{"name": "gpiochip1", "lines": 8}]},
    "cameras": [
      {"serial": "A", "model": "M", "position": "F00", "usb_port": "usb:001,002",
       "release": {"chip": "gpiochip1", "offset": 0}},
      {"serial": "A", "model": "M", "position": "F01", "usb_port": "usb:001,002",
       "release": {"chip": "gpiochip1", "offset": 0}},
      {"serial": "C", "model": "Q", "position": "F01",
       "release": {"chip": "gpiochip1", "offset": 9}, "focus": {"chip": "gpiochip7", "offset": 1}},
      {"serial": "D", "model": "M", "position": "F03"}
    ]})";
  auto r = ConfigReader::Parse(text, "bad-rig.json");
  ASSERT_TRUE(r.ok());
  RigSpec spec = ReadRigSpec(*r, true);
  std::string all;
  for (auto& e : r->errors()) all += e + "\n";
  EXPECT_NE(all.find("/cameras/1/serial: duplicate serial number A"), std::string::npos) << all;
  EXPECT_NE(all.find("/cameras/1/usb_port: two cameras on one port"), std::string::npos) << all;
  EXPECT_NE(all.find("/cameras/1/release: gpiochip1 line 0 is already wired to F00 release"),
            std::string::npos) << all;
  EXPECT_NE(all.find("/cameras/2/position: duplicate position F01"), std::string::npos) << all;
  EXPECT_NE(all.find("/cameras/2/model: unknown model 'Q'"), std::string::npos) << all;
  EXPECT_NE(all.find("/cameras/2/release: offset 9 does not exist"), std::string::npos) << all;
  EXPECT_NE(all.find("/cameras/2/focus: chip 'gpiochip7' is not declared"), std::string::npos) << all;
  EXPECT_NE(all.find("/cameras/3/release: a gpio trigger needs a release line"), std::string::npos) << all;
  EXPECT_EQ(spec.cameras[0].usb_bus, 1);
}

// An intrinsics board whose corner counts are both even or both odd looks the same turned by 180 deg
// (colours included), so the corners' order, and with it the board's fitted surface, is undefined.
TEST(RigSpecTest, RejectsABoardWithoutOrientation) {
  for (const char* board :
       {R"({"columns": 8, "rows": 6, "square_mm": 28})", R"({"columns": 7, "rows": 7, "square_mm": 28})"}) {
    const std::string text = std::string(R"({"models": {"M": {"width_px": 100, "height_px": 80, "jpeg_mb": 1}},
      "cameras": [{"serial": "A", "model": "M", "position": "F00"}], "intrinsics_board": )") +
                             board + "}";
    auto r = ConfigReader::Parse(text, "board.json");
    ASSERT_TRUE(r.ok());
    ReadRigSpec(*r, false);
    std::string all;
    for (auto& e : r->errors()) all += e + "\n";
    EXPECT_NE(all.find("/intrinsics_board/rows: the board has no defined orientation"), std::string::npos) << all;
  }
}

}  // namespace
}  // namespace facerig
