// The intrinsics board as the simulated rig photographs it: the rig file's printed chessboard
// (`intrinsics_board`) held by an operator before one body at a time, at about the rig's working
// distance, turned and moved across the view from shot to shot, the way a lens is calibrated
// (Zhang's method needs the board at several tilts; its distortion needs it near the image corners).
//
// The physical board differs from its file as a print does: its squares are printed `scale_sd` off
// their nominal size (irrelevant to intrinsics, which see the board's shape only), and its backing is
// not flat: a bow of `sag_sd_mm` at the centre (a quadratic dome over the field). What recon knows of
// it is the rig file's corner counts and square size; the pose, print scale and bow are hw_sim's
// (truth/boards.json).
//
// A sim shortcut, stated: in shot k every body sees its own board (pose k of its sequence), as if one
// operator per body held one. A real run photographs one body's board per shot (the rest see an
// empty rig, which recon skips: no board is found in them). What each photo holds is the same either
// way, so nothing the calibration does depends on the shortcut; it only saves 67 of every 68 shots.
//
// Appearance: a matte print (albedo 0.80 white, 0.04 black), box-filtered over each render sample's
// footprint (the checker is separable, so the filter is exact), under the rig's flash heads.
#pragma once

#include <Eigen/Core>
#include <memory>

#include "common/camera/camera_model.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/renderer.h"

namespace facerig::sim {

// How the physical board and its holder differ from the file and from a perfect sequence (private).
struct BoardPlacement {
  double scale_sd = 0.001;     // print scale, fraction
  double sag_sd_mm = 0.2;      // bow at the centre (aluminium composite backing: 0.1-0.3 mm)
  double distance_min = 0.85;  // distance from the body, as a fraction of its distance to the rig's aim point
  double distance_max = 1.05;
  double tilt_min_deg = 25;  // shots after the first: the board plane turned this far from facing the body ...
  double tilt_max_deg = 55;  // ... at most
  double roll_sd_deg = 8;    // in-plane rotation
  double offset_max = 0.9;   // the board's centre up to this fraction of the half image off the centre
};

class BoardScene {
 public:
  // Shot `shot` (0, 1, ...) of the board held before `camera` (any scale: placement is in mm and
  // fractions of the view), seeded by `seed` (the rig: one board) and the camera's index.
  BoardScene(const IntrinsicsBoard& spec, const RigCamera& camera, const Eigen::Vector3d& aim_mm, int shot,
             uint64_t seed, const BoardPlacement& placement = {});
  const Renderer& renderer() const { return *renderer_; }
  // world_from_board: X = R p + centre, p in the board frame (mm; x along its columns, y along its rows,
  // origin at the field's centre, z out of its back).
  const Eigen::Matrix3d& R() const { return R_; }
  const Eigen::Vector3d& center_mm() const { return center_; }
  double print_scale() const { return scale_; }
  double sag_mm() const { return sag_; }
  int shot() const { return shot_; }
  // The inner corners in the world, row-major from the first row (#corners by 3, mm; the bow included).
  Eigen::MatrixXd Corners() const;

 private:
  Eigen::Vector3d BoardToWorld(double x, double y) const;
  IntrinsicsBoard spec_;
  int shot_ = 0;
  double scale_ = 1, sag_ = 0;
  Eigen::Matrix3d R_;
  Eigen::Vector3d center_;
  std::unique_ptr<RenderMesh> mesh_;  // on the heap: the renderer points at it, and a BoardScene moves
  std::unique_ptr<Renderer> renderer_;
};

}  // namespace facerig::sim
