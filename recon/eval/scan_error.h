// Accuracy and completeness of a raw scan (MVS output) against the simulator's dense truth surface,
// DTU-style (Aanaes et al. 2016): both directions of the point-to-surface distance, in mm.
//
//   accuracy:     d(s, truth) for each scan vertex s whose closest truth point is in the face region
//   completeness: d(t, scan) for each observed truth vertex t in the face region (scan distances capped at
//                 `max_distance_mm`, and a truth vertex farther than `complete_within_mm` is missing),
//                 each vertex weighted by its area (a third of its triangles'): the fraction and the
//                 median are of the region's area, as DTU's uniformly sampled reference measures it,
//                 not of the vertex count (the truth mesh is denser around eyes, nose and lips)
//   overall:      (median accuracy + median completeness) / 2
// Face region of the dense truth: the truth vertices whose nearest ICT vertex (mesh_base.obj) is in the
// registration template's face region (Template::InFace). Observed (DTU's observability mask): seen,
// unoccluded, by at least `min_views` of the cameras (TruthObservability); skin behind the eyeballs or
// inside the mouth is not a scan's to cover. Only evaluation reads the truth.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"
#include "recon/template/template.h"

namespace facerig::recon {

// Issue #15's scan bars, in the frontal cameras' pixel footprint f (their mean distance to the face /
// focal length, mm): accuracy median <= 0.5 f and p90 <= 2 f; completeness (area of the observed
// face-region truth within 2 f of the scan) >= 95 %.
struct ScanBars {
  double accuracy_median_fp = 0.5;  // footprints
  double accuracy_p90_fp = 2.0;     // footprints
  double complete_within_fp = 2.0;  // footprints
  double min_completeness = 0.95;   // area fraction
};

struct ScanErrorOptions {
  double complete_within_mm = 1.0;  // a truth vertex counts as covered within this distance
  double max_distance_mm = 20.0;    // distance searches stop here (farther = "far")
};

struct ScanError {
  double accuracy_median_mm = 0, accuracy_p90_mm = 0, accuracy_mean_mm = 0;
  double completeness_median_mm = 0, completeness_fraction = 0;  // area fraction within complete_within_mm
  double completeness_area_mm2 = 0;                              // the observed face region's area
  double overall_mm = 0;
  int scan_points = 0, truth_points = 0;  // in the face region
  nlohmann::json ToJson() const;
};

// Per vertex of `V`: whether at least `min_views` of `cams` see it (in the image, in front, facing the
// camera, and the first hit of the ray from the camera centre within 0.2 mm of it on `occluder_V/F`,
// the whole rendered scene: skin and eyeballs).
std::vector<char> TruthObservability(const Eigen::MatrixXd& V, const Eigen::MatrixXd& N,
                                     const std::vector<RigCamera>& cams, const Eigen::MatrixXd& occluder_V,
                                     const Eigen::MatrixXi& occluder_F, int min_views);

// `scan_V`/`scan_F`: the scan; `truth_V`/`truth_F`: hw_sim's mesh_dense; `truth_base`: mesh_base's
// vertices (ICT topology, at least the template's vertices); `observed`: per truth vertex (empty = all).
// Mean over the frontal cameras (position "F..") of (distance from the camera centre to `centre`) / fx:
// the size of one pixel at the face, mm. 0 when no frontal camera.
double FrontalFootprintMm(const std::vector<RigCamera>& cams, const Eigen::Vector3d& centre);

// A scan against a capture's truth folder (hw_sim's truth/: mesh_dense.ply, mesh_base.obj,
// params.json), the scan in the truth's frame, mm. Observability is computed through the truth's
// cameras with the dense skin as occluder (min 2 views; the eyeballs are not in truth/, so skin behind
// them counts as observed where a camera sees it past the eyeball). The footprint is the frontal cameras'
// at the dense face's centroid, and the completeness distance `bars.complete_within_fp` footprints.
struct ScanTruthReport {
  ScanError error;
  double footprint_mm = 0;
  ScanBars bars;
  bool Within() const;
  nlohmann::json ToJson() const;  // ScanError's fields + footprint_mm, bars (mm), within_bars
};
Result<ScanTruthReport> CompareScanToTruthFolder(const Template& tmpl, const Eigen::MatrixXd& scan_V,
                                                 const Eigen::MatrixXi& scan_F, const std::filesystem::path& truth_dir,
                                                 const ScanBars& bars = {});

Result<ScanError> CompareScanToTruth(const Template& tmpl, const Eigen::MatrixXd& scan_V, const Eigen::MatrixXi& scan_F,
                                     const Eigen::MatrixXd& truth_V, const Eigen::MatrixXi& truth_F,
                                     const Eigen::MatrixXd& truth_base, const std::vector<char>& observed,
                                     const ScanErrorOptions& options = {});

}  // namespace facerig::recon
