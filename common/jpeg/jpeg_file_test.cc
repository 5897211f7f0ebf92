#include "common/jpeg/jpeg_file.h"

#include <gtest/gtest.h>
#include <turbojpeg.h>

#include <vector>

namespace facerig {
namespace {

std::string Encode(int w, int h) {
  std::vector<unsigned char> rgb(size_t(w) * h * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<unsigned char>((i * 7) % 251);
  tjhandle tj = tjInitCompress();
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  EXPECT_EQ(tjCompress2(tj, rgb.data(), w, 0, h, TJPF_RGB, &buf, &size, TJSAMP_420, 90, 0), 0);
  std::string out(reinterpret_cast<char*>(buf), size);
  tjFree(buf);
  tjDestroy(tj);
  return out;
}

TEST(JpegFile, ReadsSizeAndExifWritten) {
  ExifInfo exif{"Canon", "Canon EOS 5DS R", "2026:12:13 10:00:00", "043100000007", "123"};
  std::string jpeg = InsertAfterSoi(Encode(64, 40), BuildExifApp1(exif));
  jpeg = InsertAfterSoi(jpeg, PaddingSegment(5000));
  auto info = CheckJpeg(jpeg);
  ASSERT_TRUE(info.ok()) << info.error().ToString();
  EXPECT_EQ(info->width, 64);
  EXPECT_EQ(info->height, 40);
  ASSERT_TRUE(info->has_exif);
  EXPECT_EQ(info->exif.model, "Canon EOS 5DS R");
  EXPECT_EQ(info->exif.make, "Canon");
  EXPECT_EQ(info->exif.body_serial, "043100000007");
  EXPECT_EQ(info->exif.datetime, "2026:12:13 10:00:00");
  EXPECT_EQ(info->exif.subsec, "123");
}

TEST(JpegFile, TurboJpegStillDecodesWithInsertedSegments) {
  std::string jpeg = InsertAfterSoi(Encode(32, 32), PaddingSegment(65537));
  tjhandle tj = tjInitDecompress();
  int w = 0, h = 0, ss = 0, cs = 0;
  EXPECT_EQ(tjDecompressHeader3(tj, reinterpret_cast<const unsigned char*>(jpeg.data()), jpeg.size(), &w, &h,
                                &ss, &cs),
            0);
  EXPECT_EQ(w, 32);
  tjDestroy(tj);
}

TEST(JpegFile, RejectsTruncatedAndForeignData) {
  std::string jpeg = Encode(64, 40);
  auto truncated = CheckJpeg(jpeg.substr(0, jpeg.size() / 2));
  ASSERT_FALSE(truncated.ok());
  EXPECT_EQ(truncated.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(truncated.error().message.find("EOI"), std::string::npos);
  EXPECT_FALSE(CheckJpeg("hello world, not an image").ok());
  EXPECT_FALSE(CheckJpeg("").ok());
  // A broken segment length inside.
  std::string broken = jpeg;
  broken[4] = char(0xFF);
  broken[5] = char(0xFF);
  EXPECT_FALSE(CheckJpeg(broken).ok());
}

}  // namespace
}  // namespace facerig
