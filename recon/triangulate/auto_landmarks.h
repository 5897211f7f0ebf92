// Automatic 3D landmarks of a capture: the 2D landmarker (detect/face_landmarker.h) on the frontal
// photos, multi-view triangulation with the calibration (triangulate.h, robust to bad views), then
// each point moved to the closest point of the scan when it lies within snap_max_mm of it (the scan
// is the surface the registration fits; a point farther off stays where triangulated and is
// flagged). The jaw contour is left out unless asked for (see `contour`). Never reads simulator truth.
#pragma once

#include <Eigen/Core>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/photo.h"
#include "recon/detect/face_landmarker.h"
#include "recon/geom/surface_index.h"
#include "recon/triangulate/triangulate.h"

namespace facerig::recon {

struct AutoLandmarkOptions {
  DetectOptions detect;
  TriangulateOptions triangulate;
  std::vector<std::string> positions = {"F"};  // photos to detect in, by camera-position prefix; empty = all
  int min_views = 3;             // photos with a detected face needed
  int min_landmarks = 40;        // triangulated landmarks needed (registration uses those present)
  double snap_max_mm = 10.0;     // farther from the scan: not snapped, flagged
  // The jaw contour (points 0..16) is the least repeatable part of any 2D detector (for the iBUG
  // model it is even the view-dependent silhouette); by default it is left out (NaN) and the
  // registration fits the jaw to the scan surface alone.
  bool contour = false;
  // Each point's confidence (the weight registration gives it, RegisterScan): b^2 / (b^2 + sigma^2)
  // with sigma its triangulation's standard deviation (TriangulatedLandmarks::sigma_mm) and b =
  // shared_error_mm, the error a detected point keeps even when all its views agree (the detector's
  // bias, common to the views; the same meaning as ModelFitOptions::landmark_sigma_mm), mm. A point
  // its views pin down keeps about its full weight; one they disagree on, or that few views see, less.
  double shared_error_mm = 2.0;
  Status Check() const;
};

struct AutoLandmarks {
  Eigen::MatrixXd landmarks;     // #68 by 3, mm (on the scan where snapped); NaN where not triangulated
  Eigen::VectorXi inliers;       // #68 views agreeing on each point
  Eigen::VectorXd rms_px;        // #68 reprojection RMS
  Eigen::VectorXd sigma_mm;      // #68 triangulation standard deviation, mm (NaN: not triangulated)
  Eigen::VectorXd confidence;    // #68 in (0, 1] (see shared_error_mm); 0 where not triangulated
  Eigen::VectorXd snap_mm;       // #68 distance moved onto the scan (NaN: not snapped)
  std::vector<std::string> detected, no_face, dropped_views;  // photo positions
  bool contour = false;          // the jaw contour was kept
  nlohmann::json Report() const;
};

// kNotFound when fewer than min_views photos show a face; kFailedPrecondition when fewer than
// min_landmarks points triangulate.
Result<AutoLandmarks> DetectLandmarks3d(const std::vector<Photo>& photos, const FaceLandmarker& landmarker,
                                        const SurfaceIndex* scan, const AutoLandmarkOptions& options);

}  // namespace facerig::recon
