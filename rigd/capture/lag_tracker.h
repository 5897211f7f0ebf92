// Each body's release-to-exposure lag as the rig plans with it: seeded from the latest lag calibration
// and refined by the X-sync edges of every shot since (the exposure edge e_i minus the instant its
// release line was actually set, f_i), so that a body whose lag moved after calibration (warming up, a
// lens or firmware change, a drive mode's different mechanics) is planned where it now exposes.
//
// Per body, a mean m and variance v of the lag (ms), and the samples n behind them. Calibration seeds
//   m = lag_cal, v = sd_cal^2, n = samples_cal.
// A shot's measured lag x = e_i - f_i updates them with weight
//   w = max(alpha, 1 / (n + 1))                       (alpha = capture.lag_tracking_weight)
//   r = x - m,  s = max(sqrt(v), 0.1 ms),  m <- m + w r,  v <- (1 - w) (v + w r^2),  n <- n + 1.
// A residual beyond c = 4 s (a body that dozed off, a stray edge) moves m by w c s only and leaves v;
// a second one in a row on the same side is a step in the lag (two same-sided 4-sigma draws in a row:
// p ~ 5e-10 from Gaussian jitter), and m jumps to the mean of the two shots (`jumps` counts them).
// With alpha > 0 the estimate forgets: it averages about the last 1 / alpha shots. Its own error is then
// sd(m) = sigma sqrt(alpha / (2 - alpha)) for a body of per-shot jitter sigma (0.23 sigma at alpha 0.1,
// against sigma / sqrt(10) = 0.32 sigma for a 10-shot calibration); after a jump sigma / sqrt(2), which
// the following shots shrink. alpha = 0 keeps the calibration's lag (no tracking).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>

namespace facerig::rigd {

struct LagEstimate {
  double lag_ms = 0;           // mean release-to-exposure lag
  double stddev_ms = 0;        // per-shot spread about it
  int samples = 0;             // calibration shots plus tracked shots
  int tracked = 0;             // of those, shots since the calibration
  int jumps = 0;               // steps in the lag followed since the calibration
  int64_t calibration_id = 0;  // the calibration it was seeded from
};

class LagTracker {
 public:
  explicit LagTracker(double alpha = 0.1) : alpha_(alpha) {}

  // Seeds a body from calibration `calibration_id`; a body already seeded from that calibration keeps
  // its tracked state (so calling this before every shot is cheap and idempotent).
  void Seed(int64_t calibration_id, const std::string& serial, double lag_ms, double stddev_ms, int samples);
  // One shot's measured lag of a seeded body (ignored for an unseeded one, or when alpha is 0).
  void Observe(const std::string& serial, double measured_lag_ms);
  std::optional<LagEstimate> Get(const std::string& serial) const;
  // Forgets every body (the drive mode changed: the calibrated lags no longer apply either).
  void Clear() { bodies_.clear(); }
  void set_alpha(double alpha) { alpha_ = alpha; }
  double alpha() const { return alpha_; }

 private:
  struct Body {
    int64_t calibration_id = 0;
    double mean = 0, var = 0;
    int samples = 0, tracked = 0, jumps = 0;
    bool pending = false;  // the last shot was beyond c s
    double pending_x = 0;  // that shot's lag
  };
  double alpha_;
  std::map<std::string, Body> bodies_;
};

}  // namespace facerig::rigd
