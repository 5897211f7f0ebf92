// Per-scan quality report: how well the TU mesh fits its scan, from the registration's own numbers
// (never from ground truth).
//   residual: per template vertex, distance to the closest scan point (mm; -1 where none within the
//     NICP cut-off); histogram over face vertices in fixed bins (0, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, inf);
//   coverage: fraction of face vertices whose correspondence was accepted, over those the scan's
//     cameras could see when registration knew them (Registration::observed; the others are not
//     measured: residual -1, grey in the heat map);
//   landmark residuals: |TU landmark vertex - input landmark| (mm) per landmark (null if missing);
//   stages: landmark scale, rigid and model rms, NICP solves; for an expression, the model basis kept
//     and each basis's scan misfit (RegisterOptions::expression_basis);
//   displacement / texture: valid fractions when given;
//   failure flags: coverage < min_coverage, face residual mean > max_mean_residual_mm, more than
//     max_dropped_landmarks landmarks dropped (rejected as outliers), any residual of a landmark that
//     guided the fit > max_landmark_mm, any annotated landmark not held without a reason
//     ("landmark_not_held", LandmarkStatus::kUnexplained). Landmarks left out by policy (detected mobile points on an
//     expression, Registration::landmark_ignored) count as neither.
// Files: <stem>.json and <stem>_heatmap.png (the face residual painted into the UV layout, 0 mm blue
// .. heatmap_max_mm red, grey where unmatched, black outside the layout, with its colour bar below),
// and <stem>_overlay.png when the scan is given.
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/register/register.h"

namespace facerig::recon {

// Why each landmark's TU vertex is where it is (report.json "landmarks.status"): a landmark given as
// exact (LandmarkSource::kAnnotated) holds its vertex within held_landmark_mm unless one of the reasons
// applies; a vertex that left its landmark without one is kUnexplained and flags "landmark_not_held".
enum class LandmarkStatus {
  kMissing,       // not given
  kIgnored,       // given, left out by policy (a detector's mobile point on an expression) or given confidence 0
  kInconsistent,  // given, dropped by the robust landmark fit: far from where the others put it
  kOffScan,       // given, farther than off_scan_mm from the scan's surface (a hole, beyond a crop)
  kHeld,          // annotated, its vertex within held_landmark_mm
  kFaded,         // detected: its term fades during NICP, the vertex follows the surface
  kUnexplained,   // annotated, on the scan, used, and its vertex farther than held_landmark_mm
};
const char* LandmarkStatusName(LandmarkStatus s);
// The status of landmark l of `reg` given `landmarks` (#68 by 3 mm) and the TU vertex's distance to it.
LandmarkStatus LandmarkStatusOf(const Registration& reg, const Eigen::MatrixXd& landmarks, int l, double residual_mm,
                                double held_landmark_mm, double off_scan_mm);

struct ReportOptions {
  double held_landmark_mm = 1.0;  // an annotated landmark's vertex within this is held (issue #13's bar), mm
  double off_scan_mm = 1.0;       // a landmark farther than this from the scan's surface is off it, mm
  double min_coverage = 0.8;
  double max_mean_residual_mm = 0.3;
  int max_dropped_landmarks = 8;
  double max_landmark_mm = 5.0;
  double heatmap_max_mm = 0.5;
  int heatmap_size = 512;
};

struct QualityReport {
  nlohmann::json json;             // the whole report
  std::vector<std::string> flags;  // failure flags ("low_coverage", ...); empty = pass
  bool ok() const { return flags.empty(); }
};

// `landmarks`: the scan landmarks the registration used (#68 by 3 mm, NaN rows missing).
QualityReport MakeQualityReport(const std::string& scan_name, const Template& tmpl, const Registration& reg,
                                const Eigen::MatrixXd& landmarks, const ReportOptions& options);
// Adds a displacement / texture section.
void AddMapStats(QualityReport* report, const std::string& section, const nlohmann::json& stats);
// With `scan`, also <stem>_overlay.png (overlay.h: the TU mesh over the scan, front and three-quarter).
Status WriteQualityReport(const std::filesystem::path& stem, const QualityReport& report, const Template& tmpl,
                          const Registration& reg, const ReportOptions& options, const SurfaceIndex* scan = nullptr);

}  // namespace facerig::recon
