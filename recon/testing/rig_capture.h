// A rendered capture of the simulated rig for recon's tests and benchmarks: a seeded hw_sim subject
// (out-of-model shape, the take's own performance and head pose) in one expression, photographed by the
// rig's 68 true cameras (the design with hw_sim's mounting tolerance) at a fraction of full resolution.
// The photos carry the true cameras, so what is measured on them leaves the calibration's error out (its
// own bars are rig_calibration_test's). Only tests and benchmarks link this library.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/camera/photo.h"
#include "hw_sim/render/scene.h"

namespace facerig::recon::testing {

struct RigCapture {
  std::unique_ptr<sim::Scene3d> scene;  // the truth: dense skin, base mesh, landmarks, render mesh
  std::vector<Photo> photos;            // 68, in the rig's camera order
  double footprint_mm = 0;              // the frontal cameras' pixel footprint at the rig centre
  std::vector<RigCamera> Cameras() const;
};

// `scale` of full resolution (1/16 = the tests' scale), `levels` of skin subdivision (2 ~ 0.18 M vertices).
RigCapture RenderRigCapture(uint64_t seed, const std::string& expression, double scale, int levels = 2);

// The rig's 68 cameras as designed (config/rig.json's nominal poses around the rig's aim point, without
// the mounting tolerance), full resolution, in the frame of MakeSimScan's scans.
std::vector<RigCamera> DesignRigCameras();

}  // namespace facerig::recon::testing
