// COLMAP's sparse text model as `colmap model_converter --output_type TXT` writes it (COLMAP 3.8,
// src/base/reconstruction.cc), read with its observations:
//   cameras.txt   CAMERA_ID MODEL WIDTH HEIGHT PARAMS...  (PINHOLE fx fy cx cy | SIMPLE_RADIAL f cx cy k |
//                 RADIAL f cx cy k1 k2 | OPENCV fx fy cx cy k1 k2 p1 p2 | FULL_OPENCV ... k3 k4 k5 k6)
//   images.txt    IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then a line of (X Y POINT3D_ID)
//                 triples; POINT3D_ID -1 = not triangulated
//   points3D.txt  POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)...
// Pixels are in COLMAP's convention, which is RigCamera's (the top-left pixel corner at (0, 0)). The
// model's unit is whatever the reconstruction's gauge is (arbitrary for `colmap mapper`).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"

namespace facerig::recon {

struct SparseImage {
  int id = 0;
  int camera_id = 0;  // its COLMAP camera
  std::string name;
  RigCamera camera;  // intrinsics of its COLMAP camera, cam_from_world pose; index/name/serial unset
  std::vector<Eigen::Vector2d> points2d;
  std::vector<int64_t> point3d_ids;  // per 2D point; -1 = none
};

struct SparseModel {
  std::vector<SparseImage> images;
  std::map<int64_t, Eigen::Vector3d> points;  // POINT3D_ID -> X
};

// Reads `dir`/{cameras,images,points3D}.txt. kCorrupt naming the file and line on a malformed line or
// a camera model other than those above; kNotFound if a file is missing.
Result<SparseModel> ReadSparseModel(const std::filesystem::path& dir);

}  // namespace facerig::recon
