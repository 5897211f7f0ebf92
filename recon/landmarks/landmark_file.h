// 68 3D landmarks (Multi-PIE order) for a scan, from a file, for scans that come without photos:
//   JSON: {"unit": "mm" | "cm" | "m", "landmarks": [[x, y, z] | null, ... 68]}   (hw_sim's layout),
//     optionally "confidence": [c | null, ... 68], each landmark's trust in [0, 1] (RegisterScan's
//     landmark_confidence; `recon landmarks` writes its triangulated points' confidence there)
//   MeshLab picked points (.pp): <point x=".." y=".." z=".." active="1" name=".."/>; names "0".."67"
//     (or "1".."68" when no "0" appears) give the index, else document order; inactive points are
//     missing. Units as given by the caller (MeshLab stores the mesh's own units).
// Missing landmarks are NaN rows. Result: #68 by 3, millimetres.
#pragma once

#include <Eigen/Core>

#include <filesystem>

#include "common/base/result.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {

constexpr int kNumLandmarks = 68;

struct LandmarkSet {
  Eigen::MatrixXd mm;          // #68 by 3, NaN rows missing
  Eigen::VectorXd confidence;  // #68 in [0, 1], or empty when the file gives none
};

// `unit` applies to .pp files and to JSON files without a "unit" member.
Result<LandmarkSet> ReadLandmarkSet(const std::filesystem::path& path, LengthUnit unit = LengthUnit::kMillimetre);
Result<Eigen::MatrixXd> ReadLandmarks(const std::filesystem::path& path, LengthUnit unit = LengthUnit::kMillimetre);
// Writes the JSON layout (mm; NaN rows as null), atomically; `confidence` (#68, or empty) as well.
Status WriteLandmarks(const std::filesystem::path& path, const Eigen::MatrixXd& landmarks_mm,
                      const Eigen::VectorXd& confidence = Eigen::VectorXd());
int CountPresent(const Eigen::MatrixXd& landmarks);

}  // namespace facerig::recon
