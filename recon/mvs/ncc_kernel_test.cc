// The NCC kernel's two implementations against a double-precision bilinear reference written here
// from its definition (ncc_kernel.h), on a random image and random homographies near a translation.
#include "recon/mvs/ncc_kernel.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace facerig::recon {
namespace {

struct Case {
  std::vector<float> img;
  int w = 97, h = 61, stride = 101;  // a stride wider than the row, as cv::Mat can have
  float H[9];
  float px, py;
  std::vector<float> ox, oy, wt, v;
};

double Bilinear(const Case& c, double u, double v) {
  u -= 0.5;
  v -= 0.5;
  int x0 = std::min(int(std::floor(u)), c.w - 2), y0 = std::min(int(std::floor(v)), c.h - 2);
  double fx = u - x0, fy = v - y0;
  auto at = [&](int r, int col) { return double(c.img[size_t(r) * c.stride + col]); };
  return (1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1)) +
         fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1));
}

Case MakeCase(std::mt19937& rng, int n) {
  std::uniform_real_distribution<float> U(0, 1), S(-1, 1);
  Case c;
  c.img.resize(size_t(c.stride) * c.h);
  for (auto& x : c.img) x = U(rng);
  // A homography close to a translation with a little projective part, mapping the window into the image.
  float a = 0.05f;
  float M[9] = {1 + a * S(rng),  a * S(rng),      20 + 5 * S(rng), a * S(rng), 1 + a * S(rng),
                15 + 5 * S(rng), 0.001f * S(rng), 0.001f * S(rng), 1};
  for (int i = 0; i < 9; ++i) c.H[i] = M[i];
  c.px = 30 + 10 * U(rng);
  c.py = 20 + 5 * U(rng);
  int padded = (n + 7) & ~7;
  c.ox.assign(padded, 0);
  c.oy.assign(padded, 0);
  c.wt.assign(padded, 0);
  c.v.assign(padded, 0);
  for (int i = 0; i < n; ++i) {
    c.ox[i] = 5 * S(rng);
    c.oy[i] = 5 * S(rng);
    c.wt[i] = U(rng);
    c.v[i] = U(rng);
  }
  return c;
}

NccMomentSums Reference(const Case& c, int n) {
  double su = 0, suu = 0, suv = 0;
  for (int i = 0; i < n; ++i) {
    double qx = c.px + c.ox[i], qy = c.py + c.oy[i];
    double z = c.H[6] * qx + c.H[7] * qy + c.H[8];
    double u = (c.H[0] * qx + c.H[1] * qy + c.H[2]) / z, v = (c.H[3] * qx + c.H[4] * qy + c.H[5]) / z;
    double s = Bilinear(c, u, v);
    su += c.wt[i] * s;
    suu += c.wt[i] * s * s;
    suv += c.wt[i] * s * c.v[i];
  }
  return {float(su), float(suu), float(suv)};
}

void ExpectNear(const NccMomentSums& a, const NccMomentSums& b, const char* what) {
  // float sums of <= 49 terms of size <= 1: rounding is well under 1e-4 of the sum.
  EXPECT_NEAR(a.su, b.su, 1e-4 * (1 + std::abs(b.su))) << what;
  EXPECT_NEAR(a.suu, b.suu, 1e-4 * (1 + std::abs(b.suu))) << what;
  EXPECT_NEAR(a.suv, b.suv, 1e-4 * (1 + std::abs(b.suv))) << what;
}

TEST(NccKernel, BothImplementationsMatchTheDefinition) {
  std::mt19937 rng(7);
  NccKernel avx2 = NccMomentsAvx2();
  if (!avx2) std::printf("this CPU has no AVX2 + FMA: only the scalar kernel is checked\n");
  for (int n : {1, 7, 16, 25, 49}) {
    for (int rep = 0; rep < 50; ++rep) {
      Case c = MakeCase(rng, n);
      NccImage im{c.img.data(), c.w, c.h, c.stride};
      NccWindow win{c.ox.data(), c.oy.data(), c.wt.data(), c.v.data(), n};
      NccMomentSums ref = Reference(c, n);
      ExpectNear(NccMomentsScalar(im, c.H, c.px, c.py, win), ref, "scalar");
      if (avx2) ExpectNear(avx2(im, c.H, c.px, c.py, win), ref, "avx2");
    }
  }
  EXPECT_EQ(NccMoments(), avx2 ? avx2 : &NccMomentsScalar);
}

TEST(NccKernel, SamplesOnTheLastRowAndColumnStayInside) {
  // A pure translation that puts samples exactly at the image's far edge (u - 0.5 = w - 1): the
  // bilinear weights there are 1 on the last pixel, and nothing past the buffer is read (the buffer is
  // exactly the image; deploy/run-sanitizers.sh runs this test under ASan).
  Case c;
  c.w = 8;
  c.h = 8;
  c.stride = 8;
  c.img.assign(64, 0.0f);
  c.img[63] = 1.0f;  // the last pixel
  float H[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  for (int i = 0; i < 9; ++i) c.H[i] = H[i];
  c.px = 7.5f;
  c.py = 7.5f;
  c.ox.assign(8, 0);
  c.oy.assign(8, 0);
  c.wt.assign(8, 0);
  c.v.assign(8, 0);
  c.wt[0] = 1;
  std::vector<float> exact(c.img.begin(), c.img.end());  // no slack after the buffer
  NccImage im{exact.data(), c.w, c.h, c.stride};
  NccWindow win{c.ox.data(), c.oy.data(), c.wt.data(), c.v.data(), 1};
  EXPECT_FLOAT_EQ(NccMomentsScalar(im, c.H, c.px, c.py, win).su, 1.0f);
  if (NccKernel avx2 = NccMomentsAvx2()) {
    EXPECT_FLOAT_EQ(avx2(im, c.H, c.px, c.py, win).su, 1.0f);
  }
}

}  // namespace
}  // namespace facerig::recon
