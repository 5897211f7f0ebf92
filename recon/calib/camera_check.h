// Which cameras moved since a calibration, from the feature tracks of a later capture, with that
// calibration's cameras held (issue #15 part 1: "a camera that moved since the last calibration is
// detected and named").
//
// Why not compare two calibrations: each calibration has its own gauge and its own errors, which at
// the test scale are several mm (see rig_calibration.h), so two calibrations of an unmoved rig
// "differ" by more than a camera that was knocked. The previous calibration's cameras agree with one
// another to a fraction of a pixel, though, and a later capture's tracks test exactly that agreement.
//
// Inputs: `previous` (the last calibration's cameras, rig frame, mm, intrinsics at the photos' scale)
// and tracks: each a list of (camera index into `previous`, pixel in RigCamera's convention) of one
// scene point, from any later capture (here the new calibration's tracks: COLMAP's 2D feature
// positions, which do not depend on the new calibration's poses).
//
// For each camera c, with E the cameras already found moved (start: none):
//   1. For every track that c is on and that has >= `min_other_views` views of cameras not c and not
//      in E: X = the point nearest the other views' rays through the previous cameras (least squares
//      over the rays' perpendicular distances, each weighted by 1 / its range squared, so that all
//      views weigh about alike in pixels; two passes for the ranges).
//   2. Its previous pose's reprojection error r = |Project_c(X) - x_c| (px); `residual_px` is the median.
//   3. Resection: c's pose refitted to the (X, x_c), intrinsics held. Parameters: a rotation w (rad,
//      R = exp([w]x) R_prev) and a centre offset dC (mm, C = C_prev + dC). Levenberg-Marquardt on
//      sum_i h_i |Project_c(X_i) - x_i|^2 / s^2 + |w|^2 / prior_rad^2 + |dC|^2 / prior_mm^2, with a
//      forward-difference Jacobian through RigCamera::Project; h_i Huber weights (threshold 3 x
//      1.4826 x the median residual, at least 0.5 px) and s^2 (the weighted residual variance)
//      refreshed after each step; at most `max_iterations` steps. The weak prior (`prior_deg`,
//      `prior_mm`: the order of a knock) only matters along what the photos cannot see: a camera's
//      turn about the target against its shift, and its shift along the optical axis, which move the
//      image alike or not at all when the target is small against its range.
//      moved_mm = |dC|, moved_deg = |w|, with their sds along the fitted change from the inverse of
//      the Hessian above (rotation and centre together).
//   4. Detection is on what the photos do measure, the image motion: the median over c's points of
//      |Project_refitted(X) - Project_previous(X)| (px). c is moved when it exceeds the motion of the
//      options' thresholds at c's range: fx * min(tan(moved_deg), moved_mm / range), range = the
//      median distance from c to its points. So a centre offset of `moved_mm` across the line of
//      sight, or a turn of `moved_deg`, names the camera; an offset along the line of sight, which
//      the image hardly shows, is named only when it moves the image as much.
// Then the camera with the largest image motion / threshold among the moved ones not yet in E joins E,
// and 1-4 run again, until no new camera is moved (a moved camera's rays must not pull the points that
// its neighbours are checked against). A camera with fewer than `min_points` tracks is not checked
// (points < min_points, moved_mm = moved_deg = -1).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"

namespace facerig::recon {

struct CameraCheckOptions {
  double moved_mm = 1.5;    // centre offset across the line of sight (mm) that names a camera moved
  double moved_deg = 0.15;  // rotation (deg) that names a camera moved
  int min_other_views = 2;  // other cameras' views a track needs to place its point
  int min_points = 20;      // tracks a camera needs to be checked
  double prior_mm = 10;     // sd of the resection's prior on the centre offset (mm)
  double prior_deg = 1;     // ... on the rotation (deg)
  int max_iterations = 30;  // Levenberg-Marquardt steps per camera
  Status Check() const;
};

struct TrackView {
  int camera = 0;         // index into the previous cameras
  Eigen::Vector2d pixel;  // RigCamera's pixel convention, at that camera's size
};
using Track = std::vector<TrackView>;

struct CameraCheck {
  int camera = 0;           // index into the previous cameras
  int points = 0;           // tracks it was checked on
  double residual_px = -1;  // median reprojection error through its previous pose
  double refit_px = -1;     // ... through the refitted pose
  double moved_mm = -1, moved_deg = -1;
  double moved_sd_mm = -1, moved_sd_deg = -1;  // 1 sd of moved_mm / moved_deg along the fitted offset
  double image_motion_px = -1;                 // median image motion, previous against refitted pose
  double threshold_px = -1;                    // the image motion that names it (step 4)
  double range_mm = -1;                        // median distance to its points
  bool moved = false;
};

// One result per camera of `previous`, in its order. kInvalidArgument on a track view whose camera is
// out of range or on bad options.
Result<std::vector<CameraCheck>> CheckCameras(const std::vector<RigCamera>& previous, const std::vector<Track>& tracks,
                                              const CameraCheckOptions& options);

}  // namespace facerig::recon
