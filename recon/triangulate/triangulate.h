// Multi-view triangulation of the 68 face landmarks from calibrated views, robust to bad detections.
//
// For landmark l seen at pixel u_c in views c (camera model of common/camera, lens distortion
// included):
//   1. seed: for every pair of views whose rays through u_c meet at >= min_ray_angle_deg, the
//      linear (DLT) point of the pair from undistorted normalized coordinates; inliers are the views
//      whose reprojection error |project_c(X) - u_c| <= tol_c with tol_c = inlier_fraction * face_px_c
//      (the view's face size, so the tolerance means the same in every view whatever its resolution);
//      the seed with most inliers (then least summed error) wins, RANSAC exhaustively over pairs;
//   2. refine: DLT over the inliers, then Gauss-Newton on the reprojection errors; inliers recomputed;
//   3. a landmark with fewer than min_views inliers is NaN;
//   4. its uncertainty: a detector's pixel error grows with the face's size in the view, so view c's
//      residual is modelled as e_c ~ N(0, (s f_c)^2 I_2) with f_c = face_px and one noise scale s per
//      landmark (dimensionless). With n inliers, r_c = |e_c| / f_c and the prior s ~ prior_noise_fraction
//      worth prior_noise_dof observations, the scaled-inverse-chi^2 estimate is
//        s^2 = (sum_c r_c^2 + nu0 s0^2) / (2n - 3 + nu0),
//      and the point's covariance Cov = s^2 (sum_c J_c^T J_c / f_c^2)^-1 (J_c the 2 by 3 Jacobian of
//      view c's projection at the point, pixels per mm). sigma_mm = sqrt(trace(Cov) / 3), the per-axis
//      rms error: what the point's own views say about it. A bias that every view shares (a detector
//      that puts a mouth corner 2 mm off in all of them) is not in it.
// A view whose median normalized residual (error / tol_c) over the landmarks exceeds bad_view_factor
// is dropped as a whole (a wrong face, a mirrored or shifted detection) and every point is redone.
// Points are in the cameras' world frame, millimetres.
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"
#include "recon/detect/face_landmarker.h"

namespace facerig::recon {

struct LandmarkView {
  RigCamera camera;        // at the resolution of `points`
  FacePoints points;       // pixels, corner convention
  double face_px = 0;      // face size in this view (detector box width), pixels
  std::string name;        // for the report ("F04")
};

struct TriangulateOptions {
  double inlier_fraction = 0.03;    // reprojection tolerance / face size (6 px for a 200 px face, ~5 mm)
  double min_ray_angle_deg = 2.0;   // narrower pairs do not seed a point
  int min_views = 2;                // inliers a landmark needs
  double bad_view_factor = 1.5;     // median normalized residual above which a view is dropped
  int refine_iterations = 8;        // Gauss-Newton steps
  // The uncertainty's prior (step 4): a detector's typical pixel error / face size (dimensionless; the
  // inlier gate, inlier_fraction, is about 3 of it), weighed as prior_noise_dof residual components.
  double prior_noise_fraction = 0.01;
  double prior_noise_dof = 2;
  Status Check() const;
};

struct TriangulatedLandmarks {
  Eigen::MatrixXd points;            // #68 by 3, mm; NaN rows where a landmark failed
  Eigen::VectorXi inliers;           // #68: views that agree on each point
  Eigen::VectorXd rms_px;            // #68: reprojection RMS over the inliers, pixels
  Eigen::VectorXd sigma_mm;          // #68: per-axis standard deviation of each point (step 4), mm; NaN if none
  std::vector<std::string> dropped_views;
};

// kInvalidArgument with fewer than two views.
Result<TriangulatedLandmarks> TriangulateLandmarks(const std::vector<LandmarkView>& views,
                                                   const TriangulateOptions& options);

// Linear triangulation (DLT, SVD) of one point from undistorted normalized coordinates xy[i] in
// cameras[i]; world frame, mm.
Eigen::Vector3d TriangulateLinear(const std::vector<const RigCamera*>& cameras, const std::vector<Eigen::Vector2d>& xy);

}  // namespace facerig::recon
