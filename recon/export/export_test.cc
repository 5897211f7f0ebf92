#include <gtest/gtest.h>

#include <cstring>
#include <nlohmann/json.hpp>

#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "recon/export/facescape_export.h"
#include "recon/export/npz.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

fs::path Dir(const std::string& name) {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp/export" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(MultiView, PhotosByViewIndexWithTheSessionsCameras) {
  const fs::path d = Dir("multiview");
  std::vector<RigCamera> cams(3);
  for (int i = 0; i < 3; ++i) {
    cams[i].index = i;
    cams[i].serial = "SN" + std::to_string(i);
    cams[i].fx = cams[i].fy = 1000;
    cams[i].width = 64;
    cams[i].height = 48;
  }
  ASSERT_TRUE(WriteParamsJson(d / "params.json", cams).ok());
  ASSERT_TRUE(AtomicWriteFile(d / "F00_SN0.jpg", "photo zero").ok());
  ASSERT_TRUE(AtomicWriteFile(d / "F02_SN2.jpg", "photo two").ok());
  MultiViewTake t{"smile", d / "params.json", {{"SN2", d / "F02_SN2.jpg"}, {"SN0", d / "F00_SN0.jpg"}}};
  auto n = ExportMultiView({t}, 7, d / "out");
  ASSERT_TRUE(n.ok()) << n.error().ToString();
  EXPECT_EQ(*n, 2);
  const fs::path take = d / "out/7/2_smile";  // smile is the protocol's second expression
  EXPECT_EQ(*ReadFile(take / "0.jpg"), "photo zero");
  EXPECT_EQ(*ReadFile(take / "2.jpg"), "photo two");
  EXPECT_FALSE(fs::exists(take / "1.jpg"));
  auto pj = nlohmann::json::parse(*ReadFile(take / "params.json"));
  EXPECT_TRUE(pj["0_valid"].get<bool>());
  EXPECT_FALSE(pj["1_valid"].get<bool>());  // no photo of view 1 here
  EXPECT_EQ(pj["2_sn"], "SN2");
  auto back = ReadParamsJson(take / "params.json");
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->size(), 3u);

  // A body that is not a camera of the session's params, and a name outside the protocol.
  t.photos = {{"SN9", d / "F00_SN0.jpg"}};
  auto bad = ExportMultiView({t}, 7, d / "out");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("SN9"), std::string::npos) << bad.error().ToString();
  t.expression = "yawn";
  EXPECT_FALSE(ExportMultiView({t}, 7, d / "out").ok());
}

// ZIP64 records on a small archive: the layout APPNOTE 4.5.3 gives (sizes 0xFFFFFFFF in the headers,
// the real ones in extra field 1; a ZIP64 end record and locator before the classic one).
// facescape_npz_numpy_test reads such an archive with numpy (bilinear_model_test writes it).
TEST(Npz, Zip64RecordsWhenForced) {
  const fs::path d = Dir("zip64");
  NpzWriter w;
  w.ForceZip64(true);
  w.AddI32("a", {3}, {1, 2, 3});
  w.AddF32("b", {2, 2}, {1, 2, 3, 4});
  ASSERT_TRUE(w.Write(d / "x.npz").ok());
  const std::string z = *ReadFile(d / "x.npz");
  auto u32 = [&](size_t off) {
    uint32_t v;
    std::memcpy(&v, z.data() + off, 4);
    return v;
  };
  auto u64 = [&](size_t off) {
    uint64_t v;
    std::memcpy(&v, z.data() + off, 8);
    return v;
  };
  ASSERT_EQ(u32(0), 0x04034b50u);
  EXPECT_EQ(u32(18), 0xFFFFFFFFu);  // compressed size in the extra field
  const std::string a = NpyBytes("<i4", {3}, std::string("\1\0\0\0\2\0\0\0\3\0\0\0", 12));
  EXPECT_EQ(u64(30 + 5 + 4), a.size());  // "a.npy", then the extra header (id, length)
  // The classic end record points to the ZIP64 one.
  const size_t eocd = z.size() - 22;
  ASSERT_EQ(u32(eocd), 0x06054b50u);
  EXPECT_EQ(u32(eocd + 16), 0xFFFFFFFFu);
  ASSERT_EQ(u32(eocd - 20), 0x07064b50u);
  const uint64_t end64 = u64(eocd - 20 + 8);
  ASSERT_EQ(u32(end64), 0x06064b50u);
  EXPECT_EQ(u64(end64 + 24), 2u);  // entries
  const uint64_t cd = u64(end64 + 48);
  ASSERT_EQ(u32(cd), 0x02014b50u);
  EXPECT_EQ(u32(cd + 42), 0xFFFFFFFFu);  // local header offset in the extra field
}

}  // namespace
}  // namespace facerig::recon
