// The stages of one capture's reconstruction, each from its inputs to files in a folder: the scan
// read and cleaned, registration (TU mesh + reference surface + quality report), the displacement
// map, the texture, and automatic landmarks from the photos. `recon session` (pipeline.h) chains
// them per capture and the single-step commands (`recon register`, `dpmap`, `texture`, `landmarks`)
// call them one at a time. Every stage logs what it did with its time and writes atomically.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/photo.h"
#include "recon/detect/face_landmarker.h"
#include "recon/geom/surface_index.h"
#include "recon/mesh/mesh.h"
#include "recon/register/reference_surface.h"
#include "recon/register/register.h"
#include "recon/template/template.h"
#include "recon/triangulate/auto_landmarks.h"

namespace facerig::recon {

// What reading a scan did to it, for the report.
struct ScanInput {
  std::string unit;
  int split_vertices = 0, dropped_faces = 0, spikes_removed = 0;
  nlohmann::json ToJson() const;
};

// Reads a scan (`unit` kAuto guesses mm or m from its size), repairs non-manifold parts unless
// `strict_manifold`, and removes stereo spikes (recon/scan/despike.h).
Result<Mesh> LoadScan(const std::filesystem::path& path, LengthUnit unit, bool strict_manifold = false,
                      ScanInput* input = nullptr);

// The landmark source as recorded in the report: oracle (simulator truth, ablation) or file.
nlohmann::json FileLandmarkSource(bool oracle);

// reference.json: levels, rms, identity and expression coefficients.
nlohmann::json ReferenceJson(const ReferenceSurface& r);
// Its levels and identity coefficients (the prior of an expression's reference); `control` is not read.
Result<ReferenceSurface> ReadReferenceJson(const std::filesystem::path& path);

struct Registered {
  Mesh tu;
  std::optional<ReferenceSurface> reference;  // empty if its fit failed (the map then uses the TU mesh)
};

// Registers one scan and fits its reference surface; writes tu.obj, reference.obj/.json and the
// report (report.json, report_heatmap.png, report_overlay.png) into `out`. `weights` = the
// expression's blendshape weights (null for the neutral, which then needs no `neutral_tu`).
// `landmark_source` goes into the report as is (a string, or the automatic landmarks' report), and so
// does `scan_input` (what reading the scan did to it). `scan_index` (optional) is the scan's BVH.
// `reference`: the reference surface's options (its identity_modes are taken from `options`).
Result<Registered> RegisterToFolder(const Template& tmpl, const Mesh& scan, const Eigen::MatrixXd& landmarks_mm,
                                    const Eigen::VectorXd& confidence, const nlohmann::json& landmark_source,
                                    const ScanInput& scan_input, const std::map<std::string, double>* weights,
                                    const Mesh* neutral_tu, const ReferenceSurface* neutral_reference,
                                    const RegisterOptions& options, const ReferenceOptions& reference,
                                    const std::string& name, const std::filesystem::path& out,
                                    const SurfaceIndex* scan_index = nullptr);

// The displacement map of `tu` against the scan over `reference` (or the TU mesh when null), `size`
// texels square, detail up to `scale_mm`: <stem>.png, _mask.png, .exr, .json.
Status DisplacementToFiles(const Mesh& tu, const SurfaceIndex& scan, const Mesh* reference, int size, double scale_mm,
                           int threads, const std::filesystem::path& stem);

// The photos of `files` (serials matched to `cameras`), unreadable ones skipped with a warning.
Result<std::vector<Photo>> LoadPhotosLogged(const std::vector<RigCamera>& cameras,
                                            const std::vector<std::filesystem::path>& files,
                                            const std::vector<std::string>& serials);
// The photos of a folder of <position>_<serial>.jpg with the cameras of a params.json.
Result<std::vector<Photo>> LoadFolderPhotos(const std::filesystem::path& calibration, const std::filesystem::path& dir);

// The texture of `tu` from the photos (`occluder` = the scan, for visibility): <stem>.png, _views.png,
// and _gains.json (the per-camera gains divided out).
Status TextureToFiles(const Mesh& tu, const std::vector<Photo>& photos, const Mesh* occluder, int size, int threads,
                      bool exposure_compensation, const std::filesystem::path& stem);

// 68 landmarks of one capture: the detector on the photos, triangulated, snapped to `scan` (optional).
Result<AutoLandmarks> AutoLandmarksOf(const std::vector<Photo>& photos, const FaceLandmarker& model,
                                      const SurfaceIndex* scan);

}  // namespace facerig::recon
