// Accuracy of a TU mesh against the ground truth of a synthetic subject (hw_sim's mesh_base, the same
// topology, so the comparison is per vertex; no alignment is applied: both are in the scan's frame).
// Only evaluation reads the truth (tests, benchmarks, `recon eval`); the pipeline never does.
//
//   e_i = |tu_i - truth_i| (mm) for template vertex i
//   face_*:        over the face region (Template::InFace: narrow face + rest of the face, ICT 0..9408)
//   narrow_face_*: over ICT 0..6705 (eyes, nose, mouth, cheeks)
//   landmark_mm:   e at the 68 landmark vertices (Multi-PIE order), #68
//   face_mean_rigid_mm: the face mean after the rigid motion of the TU face onto the truth's that
//                  minimises the squared errors (Umeyama, no scale): the shape's error without the
//                  frame's. A diagnostic, not a bar: a scan reconstructed through calibrated cameras
//                  is in the calibration's frame, whose error is the cameras'.
// The bars (TruthBars) are face mean <= 0.5 mm and every landmark <= 2 mm.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/template/template.h"

namespace facerig::recon {

struct TruthBars {
  double face_mean_mm = 0.5;  // mean vertex error over the face region
  double landmark_mm = 2.0;   // every landmark vertex
  Status Check() const;
};

struct TruthError {
  double face_mean_mm = 0, face_p95_mm = 0, face_max_mm = 0;
  double narrow_face_mean_mm = 0;
  double face_mean_rigid_mm = 0;  // see above
  Eigen::VectorXd landmark_mm;    // #68
  int worst_landmark = -1;      // index 0..67 of the largest landmark error
  double landmark_max_mm() const { return worst_landmark < 0 ? 0 : landmark_mm(worst_landmark); }
  // Landmarks over bars.landmark_mm, and whether the face mean and every landmark are within the bars.
  std::vector<int> LandmarksOver(const TruthBars& bars) const;
  bool Within(const TruthBars& bars) const;
  nlohmann::json ToJson(const TruthBars& bars) const;
};

// `tu` is #V by 3 (V = the template's vertices), `truth` has at least V rows (hw_sim's mesh_base holds
// the whole ICT mesh; its first V vertices are the template's). Errors: wrong shapes, non-finite values.
Result<TruthError> CompareToTruth(const Template& tmpl, const Eigen::MatrixXd& tu, const Eigen::MatrixXd& truth);

}  // namespace facerig::recon
