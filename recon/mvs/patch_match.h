// CPU multi-view PatchMatch stereo: per reference view, a depth and a normal per pixel, from a few
// source views, in the spirit of Gipuma (Galliani et al. 2015) and COLMAP's patch_match_stereo
// (Schoenberger et al. 2016), which needs CUDA; this one runs on threads and OpenCV images.
//
// Geometry. Every view is an undistorted pinhole RigCamera (cam_from_world, mm; pixel centre of
// (row, col) at (col + 0.5, row + 0.5)). A hypothesis at a reference pixel p is a plane: depth d (the
// camera-frame z of the point X = d K^-1 [p; 1], mm) and a unit normal n in the reference camera frame,
// facing the camera (n . X < 0). It maps a reference pixel q to a source pixel through the homography
//   H_s = K_s (R_s + t_s n^T / (n . X)) K_r^-1,   [R_s | t_s] = source_from_reference.
// Cost. Bilateral-weighted NCC over a (2 r + 1)^2 window sampled every `window_step` px, weights
//   w(q) = exp(-(I(q) - I(p))^2 / (2 sigma_color^2) - |q - p|^2 / (2 sigma_spatial^2)),
// per source c_s = 1 - NCC in [0, 2]; the hypothesis costs the mean of the `top_k` smallest c_s
// (occlusion-robust: a source that does not see p does not vote). A sample outside a source image,
// or a plane seen edge-on by a source (angle over 80 deg), gives that source the cost 2.
// Search. Random init in [depth_min, depth_max] and normals within 60 deg of the viewing ray; then
// `iterations` red-black sweeps: each pixel of one colour tries the hypotheses of 8 neighbours of
// the other colour (4 adjacent, 4 at 5 px) and 3 refinements (a random hypothesis, perturbed depth,
// perturbed normal; the perturbation halves every sweep), keeping the cheapest. Coarse-to-fine over
// `levels` pyramid levels (factor 2): the coarser result, upsampled, initialises the finer level.
// Pixels of the same colour do not read each other, so rows run in parallel and the result does not
// depend on the thread count; the random numbers are a hash of (seed, view, level, sweep, pixel).
// Geometric consistency (FilterGeometric): a depth survives if it has cost <= max_cost and at least
// `geom_min_views` sources whose own depth at its projection reprojects back within
// `geom_max_reproj_px` and `geom_max_rel_depth` of it (forward-backward check).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"
#include "recon/mvs/colmap_format.h"

namespace facerig::recon {

struct MvsView {
  RigCamera camera;  // undistorted pinhole at this image's resolution
  cv::Mat gray;      // CV_32FC1, intensity in [0, 1]
  cv::Mat mask;      // CV_8UC1, non-zero where depth is wanted (empty: everywhere)
};

struct PatchMatchOptions {
  int window_radius = 3;      // px; the window is (2 r + 1)^2 px (at 1/16 scale, 3 beat 2 and 5)
  int window_step = 2;        // px between the window's samples
  double sigma_color = 0.1;   // intensity units (images in [0, 1])
  double sigma_spatial = -1;  // px; -1 = window_radius
  int iterations = 4;         // red-black sweeps at the coarsest level
  int fine_iterations = 2;    // sweeps at each finer level
  int levels = 2;             // pyramid levels, >= 1
  int num_sources = 8;        // source views per reference view
  int top_k = 3;              // source costs averaged per hypothesis, <= num_sources
  double min_angle_deg = 5;   // source selection: triangulation angle at the scene centre
  double max_angle_deg = 50;
  double scene_radius_mm = 180;  // depth range: the reference view's depth of the scene centre +- this
  double max_cost = 0.5;         // aggregate 1 - NCC above which a depth is dropped
  double geom_max_reproj_px = 1.0;
  double geom_max_rel_depth = 0.005;
  int geom_min_views = 2;
  uint64_t seed = 1;
  int threads = 0;  // 0 = all cores

  Status Check() const;  // kInvalidArgument naming the bad field
};

struct DepthEstimate {
  FloatMap depth;   // W x H x 1, camera z in mm; 0 = none
  FloatMap normal;  // W x H x 3, unit, camera frame, facing the camera
  FloatMap cost;    // W x H x 1, aggregate 1 - NCC; 2 where no depth
};

// The world point (mm) at camera-frame depth `depth` through the centre of pixel (row, col) of the
// undistorted camera `c`.
Eigen::Vector3d PixelPoint(const RigCamera& c, int row, int col, double depth);

// The point that the views' optical axes pass closest to (least squares), world mm.
Eigen::Vector3d ConvergencePoint(const std::vector<RigCamera>& cams);

// Up to `num_sources` views for `ref` whose triangulation angle with it at `centre` is within
// [min_angle_deg, max_angle_deg], smallest angle first (the nearest views with enough baseline).
std::vector<int> SelectSources(const std::vector<RigCamera>& cams, int ref, const Eigen::Vector3d& centre,
                               const PatchMatchOptions& options);

// Photometric PatchMatch for views[ref] against views[sources[i]].
DepthEstimate EstimateDepth(const std::vector<MvsView>& views, int ref, const std::vector<int>& sources,
                            double depth_min, double depth_max, const PatchMatchOptions& options);

// The forward-backward geometric filter above, in place; `sources[i]` are view i's sources.
void FilterGeometric(const std::vector<MvsView>& views, const std::vector<std::vector<int>>& sources,
                     const PatchMatchOptions& options, std::vector<DepthEstimate>* estimates);

}  // namespace facerig::recon
