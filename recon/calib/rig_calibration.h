// Geometric calibration of the rig from photos of its calibration target, never from truth.
//
// Pipeline (COLMAP 3.8 on CPU, by argv; recon/mvs/colmap_runner.h):
//   1. The photos of one placement of the target are copied into <workspace>/images as
//      <position>_<serial>.jpg.
//   2. `colmap feature_extractor` per camera model, with the OPENCV camera model (fx fy cx cy k1 k2 p1
//      p2), one camera per body, initialised at the model's nominal focal length (rig file: lens_mm /
//      sensor_width_mm x width, at the photos' scale), centred, no distortion; then each body that has
//      its own intrinsics (`CalibrateOptions::intrinsics`, from recon/calib/intrinsics.h) gets them,
//      scaled to the photos, in COLMAP's database (cameras.params).
//   3. `colmap matches_importer` on the pairs the design says overlap (within a placement, optical axes
//      within 70 deg; across placements, within 40 deg), `colmap mapper` (incremental SfM with the
//      intrinsics held), `colmap bundle_adjuster` (poses and points; focal lengths only with
//      `refine_intrinsics`), `colmap model_converter`. With several placements (each body's
//      photos share one COLMAP camera), each placement's rig is aligned rigidly onto the fullest
//      placement's and each body's pose is the mean over its placements; before that, with
//      `rig_bundle_adjustment`, `colmap rig_bundle_adjuster` refines all placements as one rig
//      (the bodies registered in every placement; intrinsics held; if it fails, a warning naming
//      its log, and the per-placement poses are averaged).
//      KNOWN LIMIT (issue #15 part 1): the target photos do not fix a body's focal length against its
//      distance (the sphere's depth is small against 1 m through 85 mm and 50 mm lenses), so the
//      intrinsics are held, and their error sets the centres'. Measured on the sim rig (seed 1501, one
//      placement) against the truth after a similarity, centres median / worst: at 1/16, 4.45 / 13 mm
//      with the lenses' marked focal lengths, 3.2 / 9.4 mm with board intrinsics (focal length + k1,
//      the board's surface fitted), 1.8 / 9.6 mm with the true intrinsics; at 1/4, 3.5 / 13.7 mm with
//      the marked ones, 0.43 / 1.11 mm with board intrinsics (full model, the board's surface fitted;
//      rotations 0.041 / 0.15 deg), 0.31 / 0.90 mm with the true ones (0.019 / 0.058 deg). Three
//      placements at 1/16 with board intrinsics: 2.15 / 6.81 mm, 0.064 / 0.215 deg as one rig,
//      2.38 / 7.04 mm, 0.091 / 0.275 deg with the per-placement poses averaged.
//      Refining focal length here made it worse (1 placement: 22 mm median; 3 placements 40 mm
//      apart: 8.2 mm median), as did principal point and distortion (k2 of -560).
//   4. The gauge. COLMAP's frame and unit are arbitrary. The rig frame comes from the nominal design:
//      the similarity that maps the calibrated camera centres onto the design's (robust: cameras off
//      their design by more than max(30 mm, 3 x the median) do not steer it). The metric scale comes
//      from the target: a sphere fitted to the triangulated points (from the centroid, Gauss-Newton on
//      the geometric distance) has radius r_fit in the model's unit, and scale = radius_mm / r_fit;
//      without a target in the rig file, the design's scale is used (scale_source "nominal").
//      With the scale fixed, rotation and translation are refitted onto the design centres.
//   5. Per camera: the median reprojection error of its observations (px, at the photos' scale,
//      through RigCamera's own model, so that the conversion itself is checked), its number of
//      observations, its centre in the rig frame and its offset from the design.
//   6. Against a previous calibration (optional): this capture's tracks (COLMAP's feature positions,
//      per placement) are checked through the previous calibration's cameras (camera_check.h): each
//      body's pose refitted to the points the other bodies place; one whose image moved as much as a
//      centre offset of `moved_mm` across its line of sight, or a turn of `moved_deg`, would move it
//      is named. (Two calibrations are not compared
//      with each other: each has its own gauge and errors of several mm at the test scale.)
// Output in <workspace>: params.json (FaceScape convention, rig_io.h), colmap/ (the calibrated model
// in the rig frame, mm), calibration.json (the report below), sparse/ and the COLMAP logs.
#pragma once

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"
#include "common/rig/rig_spec.h"
#include "recon/register/similarity.h"

namespace facerig::recon {

struct CalibrateOptions {
  std::string colmap = "colmap";  // the COLMAP executable (PATH lookup without a '/')
  int threads = 0;                // 0 = all cores
  // Movement since the previous calibration that names a camera as moved (camera_check.h): mm of
  // centre, deg of rotation. Half of what issue #15 asks to be found (3 mm, 0.3 deg).
  double moved_mm = 1.5;
  double moved_deg = 0.15;
  double max_median_reproj_px = 1.0;  // a calibration worse than this is refused (kFailedPrecondition)
  // A body whose calibrated focal length is further than this fraction from its lens's marked one
  // (lenses are within +-1 %) makes the calibration suspect: it is refused, naming the bodies.
  double max_focal_deviation = 0.03;
  double pair_max_angle_deg = 70;  // images of one placement matched when their design optical axes are this close
  double cross_pair_max_angle_deg = 40;  // ... of two placements (the target moved and turned)
  // Refine each body's focal length in the final bundle adjustment (principal point and distortion
  // stay at the design's). Off by default: measured worse than the lenses' marked focal lengths (see
  // the known limit above).
  bool refine_intrinsics = false;
  // With several target placements, bundle-adjust them as one rig (`colmap rig_bundle_adjuster`:
  // every placement's photos share the bodies' poses relative to each other) before the per-body
  // mean pose of step 3.
  bool rig_bundle_adjustment = true;
  // Each body's intrinsics (fx fy cx cy k1 k2 p1 p2 of RigCamera, at its width x height), by serial,
  // from its own calibration (recon/calib/intrinsics.h): held in every step instead of the lens's
  // marked focal length, a centred principal point and no distortion. Bodies not in it keep the
  // design's. Empty: the design's for all (the known limit above).
  std::map<std::string, RigCamera> intrinsics;
  Status Check() const;
};

// One photo of the target: the body (position, serial) and the file.
struct TargetPhoto {
  std::string position, serial;
  std::filesystem::path file;
  int placement = 0;  // which placement of the target (the run's target_pose)
};

struct CameraFit {
  RigCamera camera;      // rig frame, mm; intrinsics at the photos' scale
  double reproj_px = 0;  // median reprojection error of its observations
  int observations = 0;
  double design_offset_mm = 0;           // centre against the rig's nominal design
  double design_angle_deg = 0;           // optical axis against the design's
  double focal_vs_design = 0;            // fx / the design's fx - 1
  double placement_spread_mm = 0;        // rms of the centre over the placements (each rigidly aligned): precision
  // Against the previous calibration (camera_check.h; -1: none given, or too few points to check):
  double moved_mm = -1, moved_deg = -1;        // its pose refitted to this capture's points
  double moved_sd_mm = -1, moved_sd_deg = -1;  // 1 sd of those
  double moved_residual_px = -1;               // median reprojection of those points through its previous pose
  double moved_motion_px = -1;                 // median image motion, previous against refitted pose
  double moved_threshold_px = -1;              // the motion that names it moved (camera_check.h step 4)
  int moved_points = 0;                        // points it was checked on
  bool moved = false;
};

struct RigCalibration {
  std::vector<CameraFit> cameras;    // registered cameras, in rig order
  std::vector<std::string> missing;  // positions COLMAP did not register
  double median_reproj_px = 0;       // over all observations
  int points = 0;                    // triangulated target points
  int placements = 0;                // target placements photographed
  double placement_spread_mm = 0;    // median over bodies of CameraFit::placement_spread_mm
  std::string scale_source;          // "target" | "nominal"
  double target_radius_fit = 0;      // mm, after scaling (the rig file's radius when the scale is the target's)
  double target_fit_rms_mm = 0;      // of the points about the fitted sphere
  double nominal_scale_ratio = 0;    // target scale / design scale (1 = the design's size)
  std::vector<std::string> moved;    // positions found moved since the previous calibration
  int rig_bundle_adjusted = 0;       // bodies in the rig bundle adjustment (0: not run)
  std::map<std::string, double> step_seconds;
  double seconds = 0;

  std::vector<RigCamera> Cameras() const;
  nlohmann::json ToJson() const;
};

// Calibrates from one placement's photos into `workspace` (created; replaced files). `previous`
// (optional) is the last calibration's cameras, for the moved-camera check. Errors: kNotFound when
// colmap is missing (naming --colmap), kInternal when a COLMAP step fails (its log), kFailedPrecondition
// when fewer than 3 cameras register or the median reprojection error exceeds the option's.
Result<RigCalibration> CalibrateRig(const RigSpec& rig, const std::vector<TargetPhoto>& photos,
                                    const std::filesystem::path& workspace, const CalibrateOptions& options,
                                    const std::vector<RigCamera>* previous = nullptr);

// Cameras of `rig`'s nominal design at full resolution (rig frame, mm), or kFailedPrecondition naming
// the first camera without a `nominal` pose or a model without lens_mm / sensor_width_mm.
Result<std::vector<RigCamera>> DesignCameras(const RigSpec& rig);

// The similarity that maps the centres of `from`'s cameras onto those of `to`'s with the same serial
// (least squares; `robust_floor_mm` >= 0: FitSimilarityRobust with that floor). nullopt with fewer
// than 3 cameras in common. `pairs` (optional) receives the matched cameras.
std::optional<Similarity> FitCameraCentres(const std::vector<RigCamera>& from, const std::vector<RigCamera>& to,
                                           bool with_scale, double robust_floor_mm = -1,
                                           std::vector<std::pair<const RigCamera*, const RigCamera*>>* pairs = nullptr);

}  // namespace facerig::recon
