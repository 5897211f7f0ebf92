// The rig's calibration target as the simulated rig photographs it: a sphere (the rig file's
// `calibration_target`) carrying a dense, random, multi-scale speckle, placed by hand in front of the
// cameras for each calibration shot. What recon calibrate knows of it is the rig file's radius; the
// true radius, centre, spin and speckle are private to hw_sim (truth/target.json).
//
// The speckle is 3D value noise evaluated at the surface point (three octaves, 12 / 6 / 3 mm cells,
// contrast-stretched), so a point looks the same from every camera and there is no texture seam. The
// UVs carry longitude and latitude in the target's own frame; the albedo function turns them back into
// the surface point.
#pragma once

#include <Eigen/Core>
#include <memory>

#include "common/rig/rig_spec.h"
#include "hw_sim/render/renderer.h"

namespace facerig::sim {

// How the physical target differs from its specification and how an operator places it (sd; private).
// Placement 0 is the operator's first: at the aim point, turned any way. Each later placement moves the
// stand around the capture volume (the calibration procedure asks for positions a few cm apart) and
// turns the sphere a little, so that views of different placements share parts of its surface.
struct TargetPlacement {
  double radius_sd_mm = 0.05;  // a painted precision sphere
  double position_sd_mm = 10;  // placement 0, per axis, about the rig's aim point
  double move_sd_mm = 40;      // later placements, per axis, about the aim point
  double turn_sd_deg = 15;     // later placements: spin about the vertical against placement 0's
  double tilt_sd_deg = 10;     // of its polar axis from vertical
};

class TargetScene {
 public:
  // Pose `pose` (0, 1, ...) of the target centred near `aim_mm`, seeded by `seed`.
  TargetScene(const CalibrationTarget& spec, const Eigen::Vector3d& aim_mm, int pose, uint64_t seed,
              const TargetPlacement& placement = {});
  const Renderer& renderer() const { return *renderer_; }
  const Eigen::Vector3d& center_mm() const { return center_; }
  double radius_mm() const { return radius_; }
  const Eigen::Matrix3d& R() const { return R_; }  // world_from_target
  int pose() const { return pose_; }

 private:
  int pose_ = 0;
  Eigen::Vector3d center_;
  double radius_ = 0;
  Eigen::Matrix3d R_;
  uint64_t pattern_seed_ = 0;
  RenderMesh mesh_;
  std::unique_ptr<Renderer> renderer_;
};

}  // namespace facerig::sim
