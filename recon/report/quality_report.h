// Per-scan quality report: how well the TU mesh fits its scan, from the registration's own numbers
// (never from ground truth).
//   residual: per template vertex, distance to the closest scan point (mm; -1 where none within the
//     NICP cut-off); histogram over face vertices in fixed bins (0, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, inf);
//   coverage: fraction of face vertices whose correspondence was accepted;
//   landmark residuals: |TU landmark vertex - input landmark| (mm) per landmark (null if missing);
//   stages: landmark scale, rigid and model rms, NICP solves; for an expression, the model basis kept
//     and each basis's scan misfit (RegisterOptions::expression_basis);
//   displacement / texture: valid fractions when given;
//   failure flags: coverage < min_coverage, face residual mean > max_mean_residual_mm, more than
//     max_dropped_landmarks landmarks dropped (rejected as outliers), any residual of a landmark that
//     guided the fit > max_landmark_mm. Landmarks left out by policy (detected mobile points on an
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

struct ReportOptions {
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
