#include "common/image/image_io.h"

#include <png.h>
#include <turbojpeg.h>

#include <cstring>

namespace facerig {
namespace {

void PngWrite(png_structp png, png_bytep data, png_size_t len) {
  static_cast<std::string*>(png_get_io_ptr(png))->append(reinterpret_cast<char*>(data), len);
}
void PngFlush(png_structp) {}

Result<std::string> EncodePng(const uint8_t* rows, int width, int height, int color, int depth, size_t stride) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) return MakeError(ErrorCode::kInternal, "libpng init failed");
  std::string out;
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return MakeError(ErrorCode::kInternal, "libpng encoding failed");
  }
  png_set_write_fn(png, &out, PngWrite, PngFlush);
  png_set_IHDR(png, info, width, height, depth, color, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  if (depth == 16) png_set_swap(png);  // our buffer is little-endian uint16
  for (int y = 0; y < height; ++y) png_write_row(png, const_cast<png_bytep>(rows + stride * y));
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return out;
}

struct PngReadState {
  const std::string* data;
  size_t pos = 0;
};
void PngRead(png_structp png, png_bytep out, png_size_t len) {
  auto* s = static_cast<PngReadState*>(png_get_io_ptr(png));
  if (s->pos + len > s->data->size()) png_error(png, "truncated");
  std::memcpy(out, s->data->data() + s->pos, len);
  s->pos += len;
}

}  // namespace

Result<std::string> EncodePngRgb8(const std::vector<uint8_t>& rgb, int w, int h) {
  return EncodePng(rgb.data(), w, h, PNG_COLOR_TYPE_RGB, 8, static_cast<size_t>(w) * 3);
}

Result<std::string> EncodePngGray16(const std::vector<uint16_t>& g, int w, int h) {
  return EncodePng(reinterpret_cast<const uint8_t*>(g.data()), w, h, PNG_COLOR_TYPE_GRAY, 16, static_cast<size_t>(w) * 2);
}

Result<std::vector<uint16_t>> DecodePng(const std::string& data, int* w, int* h, int* channels) {
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) return MakeError(ErrorCode::kInternal, "libpng init failed");
  std::vector<uint16_t> out;
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return MakeError(ErrorCode::kCorrupt, "not a readable PNG");
  }
  PngReadState st{&data};
  png_set_read_fn(png, &st, PngRead);
  png_read_info(png, info);
  *w = static_cast<int>(png_get_image_width(png, info));
  *h = static_cast<int>(png_get_image_height(png, info));
  int depth = png_get_bit_depth(png, info), color = png_get_color_type(png, info);
  *channels = color == PNG_COLOR_TYPE_GRAY ? 1 : 3;
  if (depth == 16) png_set_swap(png);
  png_read_update_info(png, info);
  size_t rowbytes = png_get_rowbytes(png, info);
  std::vector<uint8_t> buf(rowbytes * *h);
  for (int y = 0; y < *h; ++y) png_read_row(png, buf.data() + rowbytes * y, nullptr);
  png_destroy_read_struct(&png, &info, nullptr);
  if (depth == 16) {
    out.resize(buf.size() / 2);
    std::memcpy(out.data(), buf.data(), buf.size());
  } else {
    out.assign(buf.begin(), buf.end());
  }
  return out;
}

Result<std::string> EncodeJpegRgb(const std::vector<uint8_t>& rgb, int w, int h, int quality) {
  tjhandle tj = tjInitCompress();
  if (!tj) return MakeError(ErrorCode::kInternal, "tjInitCompress failed");
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  int rc = tjCompress2(tj, rgb.data(), w, 0, h, TJPF_RGB, &buf, &size, TJSAMP_420, quality, 0);
  std::string err = rc ? tjGetErrorStr2(tj) : "";
  tjDestroy(tj);
  if (rc) return MakeError(ErrorCode::kInternal, "JPEG encoding failed: " + err);
  std::string out(reinterpret_cast<char*>(buf), size);
  tjFree(buf);
  return out;
}

Result<std::vector<uint8_t>> DecodeJpegRgb(const std::string& jpeg, int* w, int* h) {
  tjhandle tj = tjInitDecompress();
  int ss, cs;
  auto data = reinterpret_cast<const unsigned char*>(jpeg.data());
  if (tjDecompressHeader3(tj, data, jpeg.size(), w, h, &ss, &cs) != 0) {
    tjDestroy(tj);
    return MakeError(ErrorCode::kCorrupt, "not a decodable JPEG");
  }
  std::vector<uint8_t> rgb(static_cast<size_t>(*w) * *h * 3);
  int rc = tjDecompress2(tj, data, jpeg.size(), rgb.data(), *w, 0, *h, TJPF_RGB, 0);
  tjDestroy(tj);
  if (rc != 0) return MakeError(ErrorCode::kCorrupt, "JPEG decoding failed");
  return rgb;
}

}  // namespace facerig
