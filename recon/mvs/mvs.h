// Multi-view stereo for one capture: the 68 photos and the rig calibration in, a raw scan out.
//
//   photos (distorted, calibrated) --undistort (OpenCV, same K)--> workspace/images/<name>.jpg
//     --foreground mask (grey threshold, Otsu by default; the rig's backdrop is dark)-->
//     --PatchMatch per view (patch_match.h) + geometric filter--> workspace/stereo/{depth,normal}_maps/
//         <name>.geometric.bin (COLMAP's format, colmap_format.h)
//     --tracks from the depth maps (points seen consistently by a view and its sources) -->
//         workspace/sparse/{cameras,images,points3D}.txt
//     --colmap stereo_fusion--> workspace/fused.ply (points with normals, mm)
//     --colmap poisson_mesher (trimmed)--> workspace/meshed-poisson.ply
//     --crop: faces farther than crop_distance_mm from every fused point, and islands, removed--> scan
// The workspace is a valid COLMAP dense workspace: `colmap stereo_fusion` and `colmap model_converter`
// read it, and a CUDA COLMAP's patch_match_stereo could write its depth maps instead of ours.
// Every COLMAP step runs by argv with its log in workspace/logs/<step>.log and its wall time in the
// report. Units: mm, world frame of the calibration.
#pragma once

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/photo.h"
#include "recon/mesh/mesh.h"
#include "recon/mvs/patch_match.h"

namespace facerig::recon {

// Who computes the depth and normal maps. kFacerig: patch_match.h on the CPU's threads (the default;
// Debian's COLMAP has no CUDA). kColmap: `colmap patch_match_stereo` on the same workspace (images/,
// sparse/ without tracks, stereo/patch-match.cfg with our sources, the depth range given), which
// needs a COLMAP built with CUDA; its geometric maps then go through the same tracks, fusion and
// meshing. Where COLMAP has no CUDA the run stops with an error that names --depth-engine facerig.
enum class DepthEngine { kFacerig, kColmap };
const char* DepthEngineName(DepthEngine e);  // "facerig" | "colmap"

struct MvsOptions {
  DepthEngine depth_engine = DepthEngine::kFacerig;
  PatchMatchOptions patch_match;         // kFacerig's search (kColmap: its window radius only)
  std::string colmap = "colmap";         // the COLMAP executable (looked up on PATH without a '/')
  double mask_threshold = -1;            // foreground = grey > this (in [0, 1]); -1 = Otsu per image
  int mask_erode_px = 2;                 // px the mask is shrunk by (silhouette edges mix background)
  int track_stride_px = 8;               // px between track seeds in each depth map
  int fusion_min_pixels = 3;             // StereoFusion.min_num_pixels: depth samples per fused point
  double fusion_max_reproj_px = 2.0;     // StereoFusion.max_reproj_error, px
  double fusion_max_depth_error = 0.01;  // StereoFusion.max_depth_error, relative
  double fusion_max_normal_deg = 10;     // StereoFusion.max_normal_error, deg
  // PoissonMeshing.depth (octree depth); 0 = from the sampling: the smallest depth whose octree cell
  // (1.1 x the fused points' bounding cube / 2^depth, PoissonRecon's box) is at most poisson_cell_px
  // pixel footprints (a view's distance to the points' centroid / its focal length, at the finest
  // tenth of the views: the long lenses that resolve the most), within [poisson_min_depth,
  // poisson_max_depth]. A finer cell than the photos resolve only costs time (4x per level) and
  // meshes the fusion's noise.
  int poisson_depth = 0;
  double poisson_cell_px = 1.0;                       // target octree cell, in pixel footprints (auto depth)
  int poisson_min_depth = 7, poisson_max_depth = 13;  // the auto depth's range
  double poisson_trim = 5;               // PoissonMeshing.trim (density below which the surface is cut)
  double crop_distance_mm = 4.0;         // Poisson faces farther than this from every fused point go
  int threads = 0;                       // 0 = all cores (patch match and COLMAP)

  Status Check() const;  // kInvalidArgument naming the bad field
  // Every field that shapes the scan (not `colmap` or `threads`), for records and resume checks.
  nlohmann::json ToJson() const;
};

struct MvsViewReport {
  std::string name;
  std::vector<std::string> sources;
  double seconds = 0;
  double foreground_fraction = 0;  // of the image
  double valid_fraction = 0;       // of the foreground, after the geometric filter
};

struct MvsReport {
  std::filesystem::path workspace;
  std::string colmap_version;
  int width = 0, height = 0;  // of the largest view
  double undistort_seconds = 0, depth_seconds = 0, fusion_seconds = 0, mesh_seconds = 0;
  size_t tracks = 0, fused_points = 0;
  int poisson_depth = 0;       // the octree depth used
  double poisson_cell_mm = 0;  // its cell: 1.1 x the fused points' bounding cube / 2^depth
  double footprint_mm = 0;     // finest tenth over the views of distance to the fused centroid / focal length
  int poisson_vertices = 0, scan_vertices = 0, scan_faces = 0;
  int poisson_non_finite = 0;  // vertices of poisson_mesher's output with a NaN / infinite coordinate (dropped)
  std::vector<MvsViewReport> views;
  nlohmann::json ToJson() const;
};

// A point of `colmap stereo_fusion`'s output.
struct FusedPoint {
  Eigen::Vector3f X, normal;
  uint8_t rgb[3];
};

// The octree depth MvsOptions::poisson_depth = 0 picks (see there) for `points` seen by `cameras`;
// `cell_mm` and `footprint_mm` (optional) get the cell and the pixel footprint (finest tenth of the views), in mm.
int AutoPoissonDepth(const std::vector<FusedPoint>& points, const std::vector<RigCamera>& cameras, const MvsOptions& o,
                     double* cell_mm = nullptr, double* footprint_mm = nullptr);
// Reads COLMAP's fused.ply (binary little-endian or ascii; x y z nx ny nz red green blue).
Result<std::vector<FusedPoint>> ReadFusedPly(const std::filesystem::path& path);

// The crop step: keeps the faces of `mesh` whose corners are all within `distance_mm` of a point of
// `points`, then the connected components with at least a tenth of the largest one's faces.
Mesh CropToPoints(const Mesh& mesh, const std::vector<FusedPoint>& points, double distance_mm);

using MvsProgress = std::function<void(const std::string& stage, int done, int total)>;

// The pipeline above. `photos` carry their calibrated (distorted) cameras; `workspace` is created.
// Errors name the stage and the view: too few photos (< 3), a view without sources, COLMAP missing or
// failing (its log named), an empty fusion.
Result<MvsReport> RunMvs(const std::vector<Photo>& photos, const std::filesystem::path& workspace,
                         const MvsOptions& options, Mesh* scan, const MvsProgress& progress = {});

}  // namespace facerig::recon
