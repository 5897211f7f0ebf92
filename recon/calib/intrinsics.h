// Each body's intrinsics from photos of the rig's printed chessboard (rig file: `intrinsics_board`),
// held before it at several tilts: Zhang's planar calibration through OpenCV, never from truth.
//
// Per body:
//   1. Each photo (JPEG) to grey; the board's columns x rows inner corners found by
//      cv::findChessboardCornersSB (sub-pixel, its ACCURACY mode), else cv::findChessboardCorners, on
//      a copy at most 1100 px on its long side; on a larger photo they are then refined on the photo
//      itself (cv::cornerSubPix, a window under half a square); listed in the print's order whatever
//      the detector's: row by row as seen from the front, from the end whose outside square is black
//      (the print's top-left, as OpenCV's pattern generator makes it: with one of columns and rows even
//      and the other odd the far end's is white). A photo without the whole board (another body's shot,
//      the board half out of view) is skipped and counted.
//   2. cv::calibrateCamera on the corners against the board's nominal grid (square_mm; z = 0), from
//      the lens's marked focal length and the image centre, in the parameters COLMAP's OPENCV camera
//      holds: fx = fy (square pixels; `fix_aspect`), and k1 (`model` kFocalK1), or also cx, cy, k2,
//      p1, p2 (kFull); k3 is 0.
//      Minimised: sum over views v and corners i of |x_vi - project(K, d, R_v, t_v, X_i)|^2 (px^2).
//   3. Views whose RMS reprojection error exceeds `max_view_rms_px` are dropped (the board moved
//      during the exposure, a corner found on the wrong square) and the fit is redone once.
//   4. Refused (named in `failed`) with fewer than `min_views` usable views, an RMS over
//      `max_rms_px`, or a focal length further than `max_focal_deviation` from the lens's.
// Then, over all bodies at once (`board_shape` kBent, the default):
//   5. The board is not flat (a print on aluminium composite bows by a few tenths of a mm), and a
//      flat-board fit turns the bow into focal length (hw_sim's bow, 0.2 mm sd, biased every body's
//      focal length by about +0.2 %; tests/rig_calibration_test.cc, DISABLED_ZhangOnTrueCorners).
//      It is one physical board, so one surface is fitted for it, shared by every body's views:
//        z(u, v) = sum_{2 <= a + b <= 4} c_ab u^a v^b  (mm; 12 coefficients),
//      u, v the corner's position from the grid's centre over the grid's half width / height (so
//      |u|, |v| <= 1), z along the board's normal; the plane terms (1, u, v) are the views' poses'.
//      Ceres jointly over every body's intrinsics (as `model` says), every view's pose (angle-axis,
//      translation in mm, board from camera) and c, from step 2's fits, minimising the same sum over
//      all bodies; each body's RMS and standard deviations are then the joint fit's (Ceres's
//      covariance, scaled by that body's residual variance).
// The board's square size sets no intrinsic (a planar board's scale trades with its distance), so a
// print a little off size is harmless.
// Units: pixels at the photos' size, RigCamera's corner convention (the centre of pixel (0, 0) is
// (0.5, 0.5): OpenCV's cx, cy + 0.5).
#pragma once

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"
#include "common/rig/rig_spec.h"

namespace facerig::recon {

struct IntrinsicsOptions {
  int min_views = 5;                  // usable board photos a body needs (Zhang: 3 at least)
  double max_view_rms_px = 1.0;       // a view reprojecting worse than this (RMS, px) is dropped
  double max_rms_px = 0.5;            // a body's fit worse than this (RMS over its views, px) is refused
  double max_focal_deviation = 0.03;  // fraction from the lens's marked focal length (lenses: +-1 %)
  bool fix_aspect = true;             // fx = fy (DSLR sensors have square pixels)
  // Which parameters are fitted (the rest held: cx, cy at the image centre, the others at 0).
  //   kFocalK1: fx (= fy) and k1. The default: at the sim's 1/16 the board's corners do not resolve
  //     the rest (a principal point 2.6 px off the truth and k2 of +-1 to 7 where the truth is
  //     +-0.1, with 24 of 68 bodies then failing to register in recon calibrate), while holding them
  //     costs under a quarter of a pixel over the image (hw_sim's tolerance: principal point 0.2 %
  //     of the width, k2 0.05, tangential 2e-4).
  //   kFull: fx (= fy), cx, cy, k1, k2, p1, p2 (COLMAP's OPENCV model), for photos that resolve them.
  enum class Model { kFocalK1, kFull };
  Model model = Model::kFocalK1;
  // The board's surface (step 5): kBent fits its shape with the intrinsics (the default), kFlat holds
  // it flat as printed (Zhang's model; a flat board, or a single body with few views).
  enum class BoardShape { kFlat, kBent };
  BoardShape board_shape = BoardShape::kBent;
  int threads = 0;                    // bodies calibrated at once; 0 = all cores
  Status Check() const;
};

struct BoardPhoto {
  std::string position, serial;
  std::filesystem::path file;
  int shot = 0;  // the run's shot (target_pose of its capture)
};

struct BodyIntrinsics {
  RigCamera camera;                   // name, serial, model, width, height, fx fy cx cy k1 k2 p1 p2 (no pose)
  int photos = 0;                     // photos of this body given
  int views = 0;                      // ... with the whole board found and kept in the fit
  double rms_px = 0;                  // RMS reprojection error of the kept views' corners
  double fx_sd_px = 0;                // standard deviation of fx from the fit's covariance (corner noise only:
                                      // not the board's bow)
  double cx_sd_px = 0, cy_sd_px = 0;  // ... of the principal point
  double focal_vs_design = 0;         // fx / the lens's marked fx - 1
  std::vector<int> dropped;           // shots whose view was dropped by max_view_rms_px
};

// The board's fitted surface (step 5): z(u, v) in mm, see above.
struct BoardSurface {
  bool fitted = false;               // false: held flat (kFlat, or too few bodies)
  std::vector<double> coefficients;  // 12, in the order of Monomials() (mm)
  double peak_to_valley_mm = 0;      // of z over the inner corners after removing its best plane
  int bodies = 0, views = 0;         // the views it was fitted from
  // The exponents (a, b) of u^a v^b, in coefficient order: (2,0) (1,1) (0,2) (3,0) (2,1) (1,2) (0,3)
  // (4,0) (3,1) (2,2) (1,3) (0,4).
  static const std::vector<std::pair<int, int>>& Monomials();
  double Z(double u, double v) const;  // mm
};

struct IntrinsicsCalibration {
  std::vector<BodyIntrinsics> bodies;         // calibrated, in rig order
  std::map<std::string, std::string> failed;  // position -> why
  double median_rms_px = 0;
  std::string model;  // "focal-k1" | "full"
  BoardSurface board;
  double seconds = 0;
  // By serial, for CalibrateOptions::intrinsics.
  std::map<std::string, RigCamera> BySerial() const;
  nlohmann::json ToJson() const;
};

// Calibrates every body with photos in `photos` (any number per body; any order). kInvalidArgument
// for a photo of a body the rig file does not list, kFailedPrecondition when the rig file has no
// intrinsics_board or when no body calibrates (every failure named).
Result<IntrinsicsCalibration> CalibrateIntrinsics(const RigSpec& rig, const std::vector<BoardPhoto>& photos,
                                                  const IntrinsicsOptions& options);

// One body's board corners as found in its photos (RigCamera's pixel convention, row by row).
struct BoardView {
  int shot = 0;
  std::vector<Eigen::Vector2d> corners;  // columns x rows
};
struct BodyBoardViews {
  std::string serial;
  int width = 0, height = 0;  // the photos' size (px)
  int photos = 0;             // photos of the body given (with or without the board)
  std::vector<BoardView> views;
};

// Steps 2-5 on corners already found (CalibrateIntrinsics finds them in the photos); the same errors.
Result<IntrinsicsCalibration> CalibrateIntrinsicsFromCorners(const RigSpec& rig, std::vector<BodyBoardViews> bodies,
                                                             const IntrinsicsOptions& options);

// The board's inner corners in one image (grey, row-major `width` x `height`), row by row, in
// RigCamera's pixel convention; false when the whole board is not found.
bool FindBoardCorners(const std::vector<uint8_t>& grey, int width, int height, const IntrinsicsBoard& board,
                      std::vector<Eigen::Vector2d>* corners);

}  // namespace facerig::recon
