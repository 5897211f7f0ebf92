// How the rig's bodies and lights differ photometrically, so that nothing downstream can assume 68
// identical exposures. All of it is truth the pipeline does not get: recon has to cope (NCC in stereo,
// per-camera gain estimation in the texture stage).
//
// A photo's linear value is  I_c = exposure_c * wb_c (x) L(scene),  per channel, where
//   exposure_c = 2^(model_ev(m) + body_ev(c) + flicker_ev(c, shot))
//   wb_c       = model_wb(m) (x) body_wb(c)                (per-channel gains, unit mean, green = 1 on average)
// and the scene's radiance L is lit by the rig's flash heads, each at 2^(flash_ev(k, take)).
//
// Values (defaults of PhotometryOptions), from measurements where they exist:
//  - model_ev: a body model's true sensitivity against its nominal ISO. DxOMark's "measured ISO" of
//    Canon DSLRs sits roughly 0.1-0.35 EV below the nominal value and differs between models; drawn
//    uniformly in [model_ev_min, model_ev_max] per model (seeded by the model name).
//  - body_ev: unit-to-unit spread within one model (sensor gain, aperture calibration). No published
//    figure found; assumed N(0, 0.05 EV).
//  - flicker_ev: the lens stopping down to its working aperture before each exposure is not exact;
//    time-lapse practice reports 1/10 to 1/4 EV between consecutive frames at a fixed setting
//    (e.g. billcampbellphotography.com, "Time Lapse and Flicker"). Per shot, N(0, 0.07 EV), so that
//    the difference of two frames has sd 0.1 EV.
//  - model_wb / body_wb: a fixed white-balance preset is applied through each model's own colour
//    matrix, so models disagree on colour; assumed per-channel N(0, 3 %) per model and N(0, 1 %) per
//    body (red and blue; green carries the exposure).
//  - flash_ev: studio flash heads are specified to repeat within about 0.05 EV (Broncolor, Profoto
//    consistency figures); per head and take N(0, 0.02 EV).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>

namespace facerig::sim {

struct PhotometryOptions {
  double model_ev_min = -0.35;  // EV, a model's sensitivity against nominal, lower bound
  double model_ev_max = -0.10;  // EV, upper bound
  double body_ev_sd = 0.05;     // EV, per body within a model
  double flicker_ev_sd = 0.07;  // EV, per shot (aperture repeatability)
  double model_wb_sd = 0.03;    // relative, per model and channel (red, blue)
  double body_wb_sd = 0.01;     // relative, per body and channel
  double flash_ev_sd = 0.02;    // EV, per flash head and take
  // The in-span rig of earlier versions: every body and flash identical.
  static PhotometryOptions Identical() { return {0, 0, 0, 0, 0, 0, 0}; }
};

// One body's fixed response: linear gain and white balance (channel gains).
struct BodyPhotometry {
  double exposure = 1.0;  // linear, 2^(model_ev + body_ev)
  Eigen::Vector3d white_balance{1.0, 1.0, 1.0};
};

// Body `camera` of model `model` in the rig seeded by `rig_seed`.
BodyPhotometry MakeBodyPhotometry(const std::string& model, int camera, uint64_t rig_seed,
                                  const PhotometryOptions& options);

// The linear exposure factor of one shot's aperture flicker, 2^flicker_ev; `shot_key` identifies the
// exposure (same key, same factor).
double ShotFlicker(uint64_t rig_seed, int camera, uint64_t shot_key, const PhotometryOptions& options);

// The linear output of flash head `head` in take `take_key`, 2^flash_ev.
double FlashOutput(uint64_t take_key, int head, const PhotometryOptions& options);

}  // namespace facerig::sim
