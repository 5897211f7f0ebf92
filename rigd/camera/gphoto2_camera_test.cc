// The gphoto2 backend against real libgphoto2: its "Directory Browse" camera on a disk: port serves a
// folder as a card, so listing, downloading and deleting run through the same calls a DSLR gets.
#include <gtest/gtest.h>

#include <filesystem>

#include "common/fs/atomic_file.h"
#include "rigd/camera/camera_worker.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

class Gphoto2DiskTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(FACERIG_BINARY_DIR) / "test-tmp/gphoto2_disk";
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "DCIM/100CANON");
    a_ = std::string("\xFF\xD8 first image \xFF\xD9", 17);
    b_ = std::string(300000, 'x');
    ASSERT_TRUE(AtomicWriteFile(dir_ / "DCIM/100CANON/IMG_0001.JPG", a_).ok());
    ASSERT_TRUE(AtomicWriteFile(dir_ / "DCIM/100CANON/IMG_0002.JPG", b_).ok());
    spec_.index = 0;
    spec_.serial = "043100000001";
    spec_.model = "Canon EOS 5DS R";
    spec_.position = "F00";
    spec_.usb_port = "disk:" + dir_.string();
  }
  fs::path dir_;
  std::string a_, b_;
  CameraSpec spec_;
};

TEST_F(Gphoto2DiskTest, ListsDownloadsAndDeletesThroughLibgphoto2) {
  auto cam = CreateCamera("gphoto2", spec_);
  ASSERT_TRUE(cam.ok()) << cam.error().ToString();
  CameraWorker w(spec_, std::move(cam).value(), /*verify_serial=*/false);
  Status c = w.Connect();
  ASSERT_TRUE(c.ok()) << c.error().ToString();
  EXPECT_EQ(w.Snapshot().identity.model, "Directory Browse");
  auto files = w.Post([](Camera& k) { return k.ListFiles(); }).get();
  ASSERT_TRUE(files.ok()) << files.error().ToString();
  ASSERT_EQ(files->size(), 2u);
  EXPECT_EQ((*files)[0].folder, "/DCIM/100CANON");
  EXPECT_EQ((*files)[0].name, "IMG_0001.JPG");
  EXPECT_EQ((*files)[1].bytes, b_.size());
  auto data = w.Post([f = (*files)[1]](Camera& k) { return k.ReadFile(f); }).get();
  ASSERT_TRUE(data.ok()) << data.error().ToString();
  EXPECT_EQ(*data, b_);
  // Streamed through a handler-backed CameraFile: the same bytes, in pieces.
  std::string streamed;
  int pieces = 0;
  Status st = w.Post([f = (*files)[1], &streamed, &pieces](Camera& k) {
                 return k.ReadFileTo(f, [&](std::string_view p) {
                   streamed.append(p);
                   ++pieces;
                   return OkStatus();
                 });
               }).get();
  ASSERT_TRUE(st.ok()) << st.error().ToString();
  EXPECT_EQ(streamed, b_);
  EXPECT_GE(pieces, 1);
  // The host refusing a piece ends the transfer with the host's error.
  st = w.Post([f = (*files)[1]](Camera& k) {
          return k.ReadFileTo(
              f, [](std::string_view) { return Status(MakeError(ErrorCode::kResourceExhausted, "disk full")); });
        }).get();
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().code, ErrorCode::kResourceExhausted);
  auto first = w.Post([f = (*files)[0]](Camera& k) { return k.ReadFile(f); }).get();
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(*first, a_);
  Status d = w.Post([f = (*files)[0]](Camera& k) { return k.DeleteFile(f); }).get();
  ASSERT_TRUE(d.ok()) << d.error().ToString();
  EXPECT_FALSE(fs::exists(dir_ / "DCIM/100CANON/IMG_0001.JPG"));
  auto missing = w.Post([f = (*files)[0]](Camera& k) { return k.ReadFile(f); }).get();
  EXPECT_FALSE(missing.ok());
  // No FILE_ADDED from a folder: the wait ends at its deadline with nothing.
  auto ev = w.Post([](Camera& k) { return k.WaitFileAdded(NowMono() + MsToNs(50)); }).get();
  ASSERT_TRUE(ev.ok()) << ev.error().ToString();
  EXPECT_FALSE(ev->has_value());
  // A new file on the "card" is reported as added (by polling: this driver has no events).
  ASSERT_TRUE(AtomicWriteFile(dir_ / "DCIM/100CANON/IMG_0003.JPG", a_).ok());
  ev = w.Post([](Camera& k) { return k.WaitFileAdded(NowMono() + MsToNs(2000)); }).get();
  ASSERT_TRUE(ev.ok()) << ev.error().ToString();
  ASSERT_TRUE(ev->has_value());
  EXPECT_EQ((*ev)->name, "IMG_0003.JPG");
}

TEST_F(Gphoto2DiskTest, RefusesABodyWithoutTheExpectedSerial) {
  auto cam = CreateCamera("gphoto2", spec_);
  ASSERT_TRUE(cam.ok());
  CameraWorker w(spec_, std::move(cam).value(), /*verify_serial=*/true);
  Status c = w.Connect();
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.error().code, ErrorCode::kFailedPrecondition);
  EXPECT_NE(c.error().message.find("expected 043100000001"), std::string::npos) << c.error().message;
  EXPECT_EQ(w.Snapshot().state, CameraState::kRefused);
}

TEST_F(Gphoto2DiskTest, MissingPortIsAClearError) {
  spec_.usb_port = "usb:099,099";
  auto cam = CreateCamera("gphoto2", spec_);
  ASSERT_TRUE(cam.ok());
  CameraWorker w(spec_, std::move(cam).value(), true);
  Status c = w.Connect();
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().message.find("usb:099,099"), std::string::npos) << c.error().message;
  spec_.usb_port = "/dev/sda";
  EXPECT_FALSE(CreateCamera("gphoto2", spec_).ok());
}

}  // namespace
}  // namespace facerig::rigd

namespace facerig::rigd {
namespace {

TEST(Cameras, OnlyGphoto2IsBuiltIn) {
  EXPECT_EQ(CameraNames(), std::vector<std::string>{"gphoto2"});
  auto v = CreateCamera("v4l2", CameraSpec{});
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.error().message.find("gphoto2"), std::string::npos) << v.error().message;
  EXPECT_FALSE(CreateCamera("sim", CameraSpec{}).ok());  // a plug-in's (rigd/sim), not built in
}

}  // namespace
}  // namespace facerig::rigd
