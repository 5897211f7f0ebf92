// Representation power of a bilinear model (FaceScape figure 3): fit it to held-out TU meshes with
// the first k identity components, for several k, and describe the per-vertex errors as cumulative
// distributions (fraction of face vertices with error <= x mm).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <vector>

#include "common/base/result.h"
#include "recon/bilinear/bilinear_fit.h"
#include "recon/bilinear/bilinear_model.h"

namespace facerig::recon {

struct CurveRow {
  int rank = 0;                   // identity components used
  std::vector<double> errors_mm;  // every masked vertex of every mesh, sorted
  double mean_mm = 0, median_mm = 0, p90_mm = 0;
  double FractionWithin(double mm) const;
};

// `meshes`: TU meshes (#V by 3 mm each) of subjects outside the model; `ranks` each <= the model's.
Result<std::vector<CurveRow>> RepresentationPower(const BilinearModel& model,
                                                  const std::vector<Eigen::MatrixXd>& meshes,
                                                  const std::vector<int>& ranks, const std::vector<int>& mask,
                                                  const FitOptions& options = {});

// The cumulative error curves as a PNG plot (x: error 0..max_mm, y: fraction of vertices), one
// coloured line per rank with a legend; max_mm 0 = past every row's 95th percentile.
Status WriteCurvePng(const std::filesystem::path& path, const std::vector<CurveRow>& rows, double max_mm = 0);

}  // namespace facerig::recon
