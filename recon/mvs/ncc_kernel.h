// The inner loop of PatchMatch's cost (patch_match.h): one source view's samples of one reference
// window under one plane's homography, and their weighted moments.
//
// A window is n samples at offsets (off_x[i], off_y[i]) px from the reference pixel centre (px, py),
// with bilateral weights w[i] and reference values v[i]. The homography H (3 x 3, row-major, reference
// pixel -> source pixel, corner convention: pixel centres at (col + 0.5, row + 0.5)) maps sample i to
//   (u_i, v_i) = (H q_i)_xy / (H q_i)_z,  q_i = (px + off_x[i], py + off_y[i], 1),
// where the source image is looked up bilinearly. The kernel returns
//   su = sum w_i s_i,  suu = sum w_i s_i^2,  suv = sum w_i s_i v_i   (s_i the source value).
// Preconditions (the caller checks them at the window's corners): every (H q_i)_z > 0 and every
// sample lies inside the source image (0 <= u - 0.5 < width - 1, same for v); a sample that rounding
// puts on the last row or column is clamped, never read outside.
//
// Two implementations with the same arithmetic up to float rounding: a portable scalar one, and on
// x86-64 CPUs with AVX2 and FMA one that does 8 samples per instruction (gathers for the bilinear
// lookups). NccMoments picks the AVX2 one when the CPU has it; both stay callable for tests.
#pragma once

#include <cstddef>

namespace facerig::recon {

struct NccImage {
  const float* p = nullptr;  // row-major, intensities
  int w = 0, h = 0;          // px, both >= 2
  int stride = 0;            // floats per row
};

struct NccWindow {
  const float* off_x = nullptr;  // n offsets, px
  const float* off_y = nullptr;
  const float* w = nullptr;  // n weights (>= 0)
  const float* v = nullptr;  // n reference values
  int n = 0;                 // samples; the AVX2 path reads up to the next multiple of 8 (pad with w = 0, offset 0)
};

struct NccMomentSums {
  float su = 0, suu = 0, suv = 0;
};

using NccKernel = NccMomentSums (*)(const NccImage& im, const float* H, float px, float py, const NccWindow& win);

NccMomentSums NccMomentsScalar(const NccImage& im, const float* H, float px, float py, const NccWindow& win);
// nullptr when this build or this CPU has no AVX2 + FMA.
NccKernel NccMomentsAvx2();
// The fastest kernel this CPU runs.
NccKernel NccMoments();

}  // namespace facerig::recon
