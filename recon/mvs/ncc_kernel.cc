#include "recon/mvs/ncc_kernel.h"

#include <algorithm>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define FACERIG_NCC_AVX2 1
#endif

namespace facerig::recon {

NccMomentSums NccMomentsScalar(const NccImage& im, const float* H, float px, float py, const NccWindow& win) {
  const float hpx = H[0] * px + H[1] * py + H[2];
  const float hpy = H[3] * px + H[4] * py + H[5];
  const float hpz = H[6] * px + H[7] * py + H[8];
  const int xmax = im.w - 2, ymax = im.h - 2;
  NccMomentSums m;
  for (int i = 0; i < win.n; ++i) {
    const float ox = win.off_x[i], oy = win.off_y[i];
    const float inv = 1.0f / (hpz + H[6] * ox + H[7] * oy);
    const float u = (hpx + H[0] * ox + H[1] * oy) * inv - 0.5f;
    const float v = (hpy + H[3] * ox + H[4] * oy) * inv - 0.5f;
    const int x0 = std::min(int(u), xmax), y0 = std::min(int(v), ymax);
    const float fx = u - float(x0), fy = v - float(y0);
    const float* r0 = im.p + size_t(y0) * size_t(im.stride) + size_t(x0);
    const float* r1 = r0 + im.stride;
    const float a = r0[0] + fx * (r0[1] - r0[0]);
    const float b = r1[0] + fx * (r1[1] - r1[0]);
    const float s = a + fy * (b - a);
    const float ws = win.w[i] * s;
    m.su += ws;
    m.suu += ws * s;
    m.suv += ws * win.v[i];
  }
  return m;
}

#ifdef FACERIG_NCC_AVX2
namespace {

__attribute__((target("avx2,fma"))) float HorizontalSum(__m256 x) {
  __m128 s = _mm_add_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps(x, 1));
  s = _mm_add_ps(s, _mm_movehl_ps(s, s));
  s = _mm_add_ss(s, _mm_shuffle_ps(s, s, 1));
  return _mm_cvtss_f32(s);
}

__attribute__((target("avx2,fma"))) NccMomentSums MomentsAvx2(const NccImage& im, const float* H, float px, float py,
                                                              const NccWindow& win) {
  const __m256 h0 = _mm256_set1_ps(H[0]), h1 = _mm256_set1_ps(H[1]), h3 = _mm256_set1_ps(H[3]),
               h4 = _mm256_set1_ps(H[4]), h6 = _mm256_set1_ps(H[6]), h7 = _mm256_set1_ps(H[7]);
  const __m256 hpx = _mm256_set1_ps(H[0] * px + H[1] * py + H[2]);
  const __m256 hpy = _mm256_set1_ps(H[3] * px + H[4] * py + H[5]);
  const __m256 hpz = _mm256_set1_ps(H[6] * px + H[7] * py + H[8]);
  const __m256 half = _mm256_set1_ps(0.5f), one = _mm256_set1_ps(1.0f);
  const __m256i xmax = _mm256_set1_epi32(im.w - 2), ymax = _mm256_set1_epi32(im.h - 2);
  const __m256i stride = _mm256_set1_epi32(im.stride);
  const float* p00 = im.p;
  const float* p10 = im.p + im.stride;
  __m256 su = _mm256_setzero_ps(), suu = _mm256_setzero_ps(), suv = _mm256_setzero_ps();
  for (int i = 0; i < win.n; i += 8) {
    const __m256 ox = _mm256_loadu_ps(win.off_x + i), oy = _mm256_loadu_ps(win.off_y + i);
    // The same association as the scalar kernel: hp + H0 ox + H1 oy.
    const __m256 hz = _mm256_add_ps(_mm256_add_ps(hpz, _mm256_mul_ps(h6, ox)), _mm256_mul_ps(h7, oy));
    const __m256 hx = _mm256_add_ps(_mm256_add_ps(hpx, _mm256_mul_ps(h0, ox)), _mm256_mul_ps(h1, oy));
    const __m256 hy = _mm256_add_ps(_mm256_add_ps(hpy, _mm256_mul_ps(h3, ox)), _mm256_mul_ps(h4, oy));
    const __m256 inv = _mm256_div_ps(one, hz);
    const __m256 u = _mm256_sub_ps(_mm256_mul_ps(hx, inv), half);
    const __m256 v = _mm256_sub_ps(_mm256_mul_ps(hy, inv), half);
    const __m256i x0 = _mm256_min_epi32(_mm256_cvttps_epi32(u), xmax);
    const __m256i y0 = _mm256_min_epi32(_mm256_cvttps_epi32(v), ymax);
    const __m256 fx = _mm256_sub_ps(u, _mm256_cvtepi32_ps(x0));
    const __m256 fy = _mm256_sub_ps(v, _mm256_cvtepi32_ps(y0));
    const __m256i idx = _mm256_add_epi32(_mm256_mullo_epi32(y0, stride), x0);
    const __m256 g00 = _mm256_i32gather_ps(p00, idx, 4);
    const __m256 g01 = _mm256_i32gather_ps(p00 + 1, idx, 4);
    const __m256 g10 = _mm256_i32gather_ps(p10, idx, 4);
    const __m256 g11 = _mm256_i32gather_ps(p10 + 1, idx, 4);
    const __m256 a = _mm256_fmadd_ps(fx, _mm256_sub_ps(g01, g00), g00);
    const __m256 b = _mm256_fmadd_ps(fx, _mm256_sub_ps(g11, g10), g10);
    const __m256 s = _mm256_fmadd_ps(fy, _mm256_sub_ps(b, a), a);
    const __m256 ws = _mm256_mul_ps(_mm256_loadu_ps(win.w + i), s);
    su = _mm256_add_ps(su, ws);
    suu = _mm256_fmadd_ps(ws, s, suu);
    suv = _mm256_fmadd_ps(ws, _mm256_loadu_ps(win.v + i), suv);
  }
  return {HorizontalSum(su), HorizontalSum(suu), HorizontalSum(suv)};
}

}  // namespace
#endif

NccKernel NccMomentsAvx2() {
#ifdef FACERIG_NCC_AVX2
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has ? &MomentsAvx2 : nullptr;
#else
  return nullptr;
#endif
}

NccKernel NccMoments() {
  NccKernel k = NccMomentsAvx2();
  return k ? k : &NccMomentsScalar;
}

}  // namespace facerig::recon
