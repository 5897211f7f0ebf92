#include "rigd/capture/lag_tracker.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace facerig::rigd {
namespace {

TEST(LagTracker, FollowsAStepInTheLagGeometrically) {
  // Without jitter and below the clip (4 s = 12 ms > 8 ms), m_k = lag + D (1 - (1 - alpha)^k).
  LagTracker t(0.1);
  t.Seed(1, "A", 55, 3, 10);
  const double D = 8;
  for (int k = 1; k <= 30; ++k) {
    t.Observe("A", 55 + D);
    EXPECT_NEAR(t.Get("A")->lag_ms, 55 + D * (1 - std::pow(0.9, k)), 1e-9) << k;
  }
  EXPECT_EQ(t.Get("A")->tracked, 30);
  EXPECT_EQ(t.Get("A")->samples, 40);
}

TEST(LagTracker, ClipsAnOutlierAtFourSdAndJumpsOnASecondOneOnTheSameSide) {
  LagTracker t(0.1);
  t.Seed(1, "A", 55, 3, 10);
  t.Observe("A", 55 + 500);  // a body that dozed off: moves the lag by w * 4 s only
  EXPECT_NEAR(t.Get("A")->lag_ms, 55 + 0.1 * 4 * 3, 1e-9);
  EXPECT_NEAR(t.Get("A")->stddev_ms, 3, 1e-12);  // an outlier does not widen the spread
  t.Observe("A", 55.5);                          // back in line: no jump
  EXPECT_EQ(t.Get("A")->jumps, 0);
  // The lag moved by 60 ms: two shots beyond 4 s on the same side and the plan follows at once.
  t.Observe("A", 115);
  EXPECT_EQ(t.Get("A")->jumps, 0);
  t.Observe("A", 117);
  EXPECT_EQ(t.Get("A")->jumps, 1);
  EXPECT_NEAR(t.Get("A")->lag_ms, 116, 1e-9);
  // Two outliers on opposite sides are not a step.
  LagTracker u(0.1);
  u.Seed(1, "A", 55, 3, 10);
  u.Observe("A", 80);
  u.Observe("A", 30);
  EXPECT_EQ(u.Get("A")->jumps, 0);
  EXPECT_LT(std::abs(u.Get("A")->lag_ms - 55), 2.5);
}

TEST(LagTracker, SteadyStateErrorIsSigmaTimesSqrtAlphaOverTwoMinusAlpha) {
  // The exponentially weighted mean of N(mu, sigma^2) shots has sd sigma sqrt(alpha / (2 - alpha)).
  // Over 20000 shots whose estimates are correlated over about 2 / alpha = 20 shots, the sample sd has
  // a relative standard error of about 1 / sqrt(2 * 20000 / 20) = 2.2 %: the bound is 10 % (4.5 se).
  const double alpha = 0.1, sigma = 5, mu = 97;
  LagTracker t(alpha);
  t.Seed(1, "S", mu, sigma, 10);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> jitter(0, sigma);
  for (int i = 0; i < 200; ++i) t.Observe("S", mu + jitter(rng));  // burn-in
  double sum = 0, sum2 = 0, sd_sum = 0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    t.Observe("S", mu + jitter(rng));
    double e = t.Get("S")->lag_ms - mu;
    sum += e;
    sum2 += e * e;
    sd_sum += t.Get("S")->stddev_ms;
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  const double expected = sigma * std::sqrt(alpha / (2 - alpha));
  EXPECT_NEAR(sd, expected, 0.10 * expected);
  EXPECT_NEAR(mean, 0, 4 * expected * std::sqrt(20.0 / n));  // unbiased, within 4 se
  // The tracked spread estimates sigma. The residual about the moving mean has E[r^2] = sigma^2 +
  // var(m) = 2 sigma^2 / (2 - alpha), and the recursion's fixed point is E[v] = (1 - alpha) E[r^2]:
  // sqrt(E[v]) = 0.973 sigma at alpha 0.1. E[sqrt v] is under it by about var(v) / (8 E[v]^2) (v averages
  // ~2 / alpha = 20 squares: relative variance 2 / 20), i.e. 1.3 %; the bound is 5 %.
  const double expected_sd = sigma * std::sqrt(2 * (1 - alpha) / (2 - alpha));
  EXPECT_NEAR(sd_sum / n, expected_sd, 0.05 * expected_sd);
}

TEST(LagTracker, SeedIsIdempotentPerCalibrationAndAlphaZeroKeepsIt) {
  LagTracker t(0.1);
  t.Seed(1, "A", 55, 3, 10);
  t.Observe("A", 60);
  const double tracked = t.Get("A")->lag_ms;
  t.Seed(1, "A", 55, 3, 10);  // same calibration: the tracked state stays
  EXPECT_DOUBLE_EQ(t.Get("A")->lag_ms, tracked);
  t.Seed(2, "A", 56, 3, 10);  // a new calibration replaces it
  EXPECT_DOUBLE_EQ(t.Get("A")->lag_ms, 56);
  EXPECT_EQ(t.Get("A")->tracked, 0);
  t.Observe("B", 1);  // never seeded: ignored
  EXPECT_FALSE(t.Get("B"));
  LagTracker off(0);
  off.Seed(1, "A", 55, 3, 10);
  off.Observe("A", 80);
  EXPECT_DOUBLE_EQ(off.Get("A")->lag_ms, 55);
}

}  // namespace
}  // namespace facerig::rigd
