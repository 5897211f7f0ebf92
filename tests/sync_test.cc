// Exposure sync at the simulator's realistic shutter timing (hw_sim/rig/shutter_timing.h: 3 ms sd on the
// 30 frontal bodies, 7 ms on the 38 side bodies, from published measurements), with every bound derived
// from that model, computed here from the sim's true lags and jitters:
//   - shutter sync (lag compensation only): every capture over 5 ms is flagged; the retake rate is the
//     one the model predicts; the spread's median is within 1.1 x the jitter floor;
//   - flash-window sync: >= 99 % of captures have every shutter open for the whole flash (effective sync
//     = the 1 ms flash), the rate of misses is the model's, and the shutters' own spread is reported;
//   - mirror lock-up and live view: the rig runs in them and their shorter, steadier lag shows.
#include <algorithm>
#include <cmath>
#include <string>

#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {

double Phi(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }
double PhiDensity(double z) { return std::exp(-0.5 * z * z) / std::sqrt(2 * M_PI); }

// P(max_i X_i - min_i X_i <= w) for independent X_i ~ N(mu_i, sd_i^2): the minimum is some X_i = x and
// every other X_j lies in [x, x + w]:  sum_i int f_i(x) prod_{j != i} (F_j(x + w) - F_j(x)) dx.
double ProbRangeAtMost(const std::vector<double>& mu, const std::vector<double>& sd, double w) {
  double lo = 1e300, hi = -1e300;
  for (size_t i = 0; i < mu.size(); ++i) lo = std::min(lo, mu[i] - 9 * sd[i]), hi = std::max(hi, mu[i] + 9 * sd[i]);
  const double dx = 0.002;
  double p = 0;
  std::vector<double> cell(mu.size());
  for (double x = lo; x <= hi; x += dx) {
    double prod = 1;
    int zeros = 0;
    for (size_t j = 0; j < mu.size(); ++j) {
      cell[j] = Phi((x + w - mu[j]) / sd[j]) - Phi((x - mu[j]) / sd[j]);
      if (cell[j] <= 0) ++zeros;
      else prod *= cell[j];
    }
    if (zeros > 1) continue;
    for (size_t i = 0; i < mu.size(); ++i) {
      double others = zeros == 0 ? prod / cell[i] : (cell[i] <= 0 ? prod : 0);
      p += PhiDensity((x - mu[i]) / sd[i]) / sd[i] * others * dx;
    }
  }
  return std::clamp(p, 0.0, 1.0);
}

// The median of that range (bisection on ProbRangeAtMost).
double MedianRange(const std::vector<double>& mu, const std::vector<double>& sd) {
  double a = 0, b = 200;
  for (int k = 0; k < 40; ++k) {
    double m = 0.5 * (a + b);
    (ProbRangeAtMost(mu, sd, m) < 0.5 ? a : b) = m;
  }
  return 0.5 * (a + b);
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// The count of k events in n trials of probability p lies within 4 binomial sd (+1 for the
// discreteness at p near 0 or 1).
void ExpectBinomial(int k, int n, double p, const char* what) {
  const double sd = std::sqrt(n * p * (1 - p));
  EXPECT_LE(std::abs(k - n * p), 4 * sd + 1) << what << ": " << k << " of " << n << ", model p = " << p;
}

struct Truth {
  std::vector<double> offset_ms;  // true lag - calibrated lag, per body
  std::vector<double> sd_ms;      // true per-shot jitter
};

// Calibrates with `shots` test shots and checks each body's lag against the truth: the median of n
// Gaussian draws has sd 1.2533 sd/sqrt(n); 4 of those (68 bodies: P(any outside) ~ 0.4 %).
Truth Calibrate(testing::SimRig& rig, int shots) {
  Truth t;
  auto cal = rig.controller->CalibrateLag(shots);
  EXPECT_TRUE(cal.ok()) << cal.error().ToString();
  for (int i = 0; i < 68; ++i) {
    const auto& pos = rig.config.rig.cameras[i].position;
    const double sd = rig.world()->TrueJitterMs(i), truth = rig.world()->TrueLagMs(i);
    const double got = cal->lags.at(pos).lag_ms;
    EXPECT_NEAR(got, truth, 4 * 1.2533 * sd / std::sqrt(shots)) << pos;
    t.offset_ms.push_back(truth - got);
    t.sd_ms.push_back(sd);
  }
  return t;
}

bool HasFlag(const CaptureReport& r, const std::string& prefix) {
  return std::any_of(r.flags.begin(), r.flags.end(), [&](const std::string& f) { return f.rfind(prefix, 0) == 0; });
}

const nlohmann::json kScale = {{"image_scale", 1.0 / 64}, {"write_ms", 5}};

TEST(Sync, ShutterSyncFlagsEveryCaptureOverTheLimitAtTheRateTheJitterModelPredicts) {
  testing::SimRig rig("sync_shutter", {{"sim", kScale}, {"capture", {{"sync", "shutter"}, {"max_release_late_ms", 0.3}}}});
  ASSERT_TRUE(rig.controller->Preflight().ok);
  Truth t = Calibrate(rig, 20);
  rig.StartSubject("S0100");
  const double limit = rig.config.capture.spread_limit_ms;
  const double p_retake = 1 - ProbRangeAtMost(t.offset_ms, t.sd_ms, limit);
  const double floor = MedianRange(std::vector<double>(68, 0.0), t.sd_ms);
  std::vector<double> spreads;
  int over = 0, late = 0;
  for (int k = 0; k < 60; ++k) {
    auto rep = rig.controller->Capture("neutral", k > 0);
    ASSERT_TRUE(rep.ok()) << rep.error().ToString();
    ASSERT_GE(rep->spread_ms, 0);
    EXPECT_EQ(rep->spread_ms, rep->shutter_spread_ms);
    if (HasFlag(*rep, "late_release:")) {  // a host stall (a property of the machine): not the model's
      ++late;
      continue;
    }
    spreads.push_back(rep->spread_ms);
    if (rep->spread_ms > limit) {
      ++over;
      EXPECT_EQ(rep->status, CaptureStatus::kFlagged);
      EXPECT_TRUE(rep->retake_recommended);
      EXPECT_EQ(rep->flags.at(0), "spread");
    } else {
      EXPECT_EQ(rep->status, CaptureStatus::kComplete) << rep->ToJson().dump();
    }
  }
  ASSERT_GE(spreads.size(), 40u) << late << " host stalls";
  ExpectBinomial(over, static_cast<int>(spreads.size()), p_retake, "captures over the limit");
  // The floor is the median range of the jitter alone; the calibration's error adds about
  // 1.57/20 of the variance (median of 20 shots), the sample median of >= 40 captures a few %.
  const double median = Median(spreads);
  EXPECT_LE(median, 1.1 * floor);
  EXPECT_GE(median, 0.9 * floor);
  RecordProperty("shutter_sync_median_spread_ms", std::to_string(median));
  RecordProperty("shutter_sync_retake_rate", std::to_string(double(over) / spreads.size()));
  std::printf("shutter sync: median spread %.2f ms (jitter floor %.2f ms), %d of %zu over %.0f ms (model %.3f), "
              "%d host stalls\n", median, floor, over, spreads.size(), limit, p_retake, late);

  // Without compensation the two body models' lags (55 and 97 ms) differ by ~40 ms: always flagged.
  rig.controller->SetCompensation(false);
  for (int j = 0; j < 5; ++j) {
    auto rep = rig.controller->Capture("smile", j > 0);
    ASSERT_TRUE(rep.ok());
    EXPECT_GT(rep->spread_ms, 25.0);
    EXPECT_EQ(rep->status, CaptureStatus::kFlagged);
    EXPECT_EQ(rep->flags.at(0), "spread");
  }
}

TEST(Sync, FlashWindowPutsTheFlashInsideEveryOpenShutter) {
  testing::SimRig rig("sync_flash", {{"sim", kScale}, {"capture", {{"sync", "flash_window"}, {"max_release_late_ms", 0.3}}}});
  ASSERT_TRUE(rig.controller->Preflight().ok);
  Truth t = Calibrate(rig, 20);
  rig.StartSubject("S0101");
  const double shutter_ms = 100, flash_ms = rig.config.capture.flash_duration_ms;
  ASSERT_EQ(rig.config.capture.flash_shutter, "1/10");
  // The model's chance that some body misses: its opening, offset by the calibration error and its
  // jitter, leaves the planned margin on either side (the strobe is centred in the common window).
  double p_all_hit = 1;
  for (int i = 0; i < 68; ++i) {
    const double m = 0.5 * (shutter_ms - flash_ms);
    p_all_hit *= Phi((m - t.offset_ms[i]) / t.sd_ms[i]) - Phi((-m - t.offset_ms[i]) / t.sd_ms[i]);
  }
  const double floor = MedianRange(std::vector<double>(68, 0.0), t.sd_ms);
  int hit = 0, missed = 0, late = 0, n = 0;
  std::vector<double> shutter_spreads;
  for (int k = 0; k < 150; ++k) {
    auto rep = rig.controller->Capture("neutral", k > 0);
    ASSERT_TRUE(rep.ok()) << rep.error().ToString();
    ASSERT_EQ(rep->sync, "flash_window");
    ASSERT_FALSE(rep->flash.is_null());
    if (HasFlag(*rep, "late_release:")) {
      ++late;
      continue;
    }
    ++n;
    shutter_spreads.push_back(rep->shutter_spread_ms);
    // The planned margin is the model's: half the shutter time less half the flash.
    EXPECT_NEAR(rep->flash["planned_margin_ms"].get<double>(), 0.5 * (shutter_ms - flash_ms), 1e-6);
    if (HasFlag(*rep, "flash_missed:")) {
      ++missed;
      EXPECT_EQ(rep->status, CaptureStatus::kFlagged);
      continue;
    }
    ++hit;
    EXPECT_EQ(rep->spread_ms, flash_ms);  // every frame saw the same 1 ms flash
    EXPECT_LE(rep->spread_ms, 1.0);
    EXPECT_GT(rep->flash["window_ms"].get<double>(), flash_ms);
    EXPECT_EQ(rep->status, CaptureStatus::kComplete) << rep->ToJson().dump();
    // The shutters themselves are as far apart as the jitter puts them: that is what the flash fixes.
    EXPECT_GT(rep->shutter_spread_ms, rig.config.capture.spread_limit_ms);
  }
  ASSERT_GE(n, 100) << late << " host stalls";
  EXPECT_GE(hit, static_cast<int>(std::ceil(0.99 * n)));
  ExpectBinomial(missed, n, 1 - p_all_hit, "captures with a body outside the flash");
  const double median = Median(shutter_spreads);
  EXPECT_LE(median, 1.1 * floor);
  EXPECT_GE(median, 0.9 * floor);
  RecordProperty("flash_window_hit_rate", std::to_string(double(hit) / n));
  RecordProperty("flash_window_shutter_spread_median_ms", std::to_string(median));
  std::printf("flash window: %d of %d captures with every shutter open for the flash (model %.5f), shutter spread "
              "median %.2f ms (floor %.2f), %d host stalls\n", hit, n, p_all_hit, median, floor, late);
}

// A body whose lag moved after the lag calibration (sim fault lag_shift: +60 ms on F03, more than the
// 49.5 ms margin of a 1/10 s flash window, so its shutter opens after the flash): the X-sync edges of the
// shots since show the move, and the plan follows it. With lag_tracking_weight 0 (calibration only) every
// capture misses the flash on F03; with tracking, the first two do (a single shot beyond 4 sd is taken
// as an outlier, a second one on the same side as a step: LagTracker) and the rest do not. The tracked
// lag is then the mean of the shots since the step: within 4 sd / sqrt(2) of the truth.
TEST(Sync, TheFlashPlanFollowsALagThatMovedSinceCalibration) {
  for (double weight : {0.0, 0.1}) {
    SCOPED_TRACE(weight);
    testing::SimRig rig(weight > 0 ? "sync_lag_tracked" : "sync_lag_calibrated",
                        {{"sim", kScale}, {"capture", {{"sync", "flash_window"}, {"lag_tracking_weight", weight}}}});
    ASSERT_TRUE(rig.controller->Preflight().ok);
    Calibrate(rig, 10);
    rig.StartSubject("S0103");
    const CameraSpec& f03 = *rig.config.rig.Find("F03");
    sim::Fault shift{sim::FaultKind::kLagShift, "F03"};
    shift.shift_ms = 60;
    ASSERT_TRUE(rig.world()->Inject(shift).ok());
    std::vector<bool> missed;
    for (int k = 0; k < 5; ++k) {
      auto rep = rig.controller->Capture("neutral", k > 0);
      ASSERT_TRUE(rep.ok()) << rep.error().ToString();
      missed.push_back(std::find(rep->flags.begin(), rep->flags.end(), "flash_missed:F03") != rep->flags.end());
    }
    if (weight == 0) {
      EXPECT_EQ(missed, std::vector<bool>(5, true));
      continue;
    }
    EXPECT_EQ(missed, (std::vector<bool>{true, true, false, false, false}));
    auto est = rig.controller->LagEstimates().at("F03");
    EXPECT_EQ(est.jumps, 1);
    EXPECT_EQ(est.tracked, 5);
    EXPECT_NEAR(est.lag_ms, rig.world()->TrueLagMs(f03.index),
                4 * rig.world()->TrueJitterMs(f03.index) / std::sqrt(2.0));
    EXPECT_NEAR(rig.controller->CurrentLags().at("F03"), est.lag_ms, 1e-9);
  }
}

TEST(Sync, MirrorLockupAndLiveViewShortenAndSteadyTheLag) {
  double viewfinder_floor = 0;
  for (const char* mode : {"viewfinder", "mirror_lockup", "live_view"}) {
    testing::SimRig rig(std::string("sync_") + mode,
                        {{"sim", kScale}, {"capture", {{"sync", "flash_window"}, {"drive_mode", mode}}}});
    auto pre = rig.controller->Preflight();
    ASSERT_TRUE(pre.ok) << pre.ToJson().dump();
    for (int i = 0; i < 68; ++i) EXPECT_EQ(DriveModeName(rig.world()->TrueDriveMode(i)), mode);  // set by pre-flight
    Truth t = Calibrate(rig, 10);
    const double floor = MedianRange(std::vector<double>(68, 0.0), t.sd_ms);
    if (std::string(mode) == "viewfinder") viewfinder_floor = floor;
    else EXPECT_LT(floor, 0.6 * viewfinder_floor) << mode;  // 66/115 (lock-up), 52/123 (live view)
    rig.StartSubject("S0102");
    for (int k = 0; k < 3; ++k) {
      auto rep = rig.controller->Capture("neutral", k > 0);
      ASSERT_TRUE(rep.ok()) << rep.error().ToString();
      EXPECT_EQ(rep->verified, 68) << mode;
      EXPECT_FALSE(HasFlag(*rep, "flash_missed:")) << mode << rep->ToJson().dump();
      EXPECT_FALSE(HasFlag(*rep, "no_exposure:")) << mode << rep->ToJson().dump();
    }
    std::printf("%s: median shutter spread floor %.2f ms\n", mode, floor);
  }
}

}  // namespace
}  // namespace facerig::rigd
