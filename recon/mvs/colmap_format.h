// COLMAP's dense-workspace formats, exactly as COLMAP 3.8 reads them (src/mvs/mat.h, src/base/
// reconstruction.cc), so that `colmap stereo_fusion` and `colmap model_converter` run on what we write.
//
// Depth and normal maps (`stereo/depth_maps/<image>.<type>.bin`, `stereo/normal_maps/...`):
//   an ASCII header "W&H&C&" (width, height, channels in decimal, each followed by '&'), then W*H*C
//   little-endian float32 stored channel-planar: value(row, col, c) at index c*W*H + row*W + col.
//   Depth (C = 1) is the camera-frame z in mm (not the ray length); 0 marks "no depth" (fusion skips
//   depth <= 0). Normals (C = 3) are unit vectors in the camera frame (x right, y down, z forward)
//   facing the camera (n . ray < 0).
// Sparse text model (`sparse/cameras.txt`, `images.txt`, `points3D.txt`):
//   cameras.txt  CAMERA_ID PINHOLE W H fx fy cx cy (one camera per image; the workspace is undistorted)
//   images.txt   IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME (cam_from_world, mm), then a line of
//                POINTS2D as (X Y POINT3D_ID) triples
//   points3D.txt POINT3D_ID X Y Z R G B ERROR then (IMAGE_ID POINT2D_IDX) pairs
//   stereo_fusion picks each image's neighbours from the tracks (shared points and their triangulation
//   angle): a model without tracks fuses nothing, silently.
// Pixel convention of the dense workspace: COLMAP's patch match and fusion put depth sample (row, col)
//   at image coordinate (col, row) under the camera's K, i.e. pixel centres at integers. Our cameras
//   (RigCamera) put the centre of pixel (0, 0) at (0.5, 0.5); WriteDenseModel therefore writes
//   cx - 0.5, cy - 0.5, so that fusion back-projects each sample through its pixel's centre.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"

namespace facerig::recon {

// A float image in COLMAP's channel-planar layout.
struct FloatMap {
  int width = 0, height = 0, channels = 0;
  std::vector<float> data;  // channels * height * width; index c*W*H + row*W + col

  FloatMap() = default;
  FloatMap(int w, int h, int c, float fill = 0.0f) : width(w), height(h), channels(c), data(size_t(w) * h * c, fill) {}
  float& at(int row, int col, int c = 0) { return data[(size_t(c) * height + row) * width + col]; }
  float at(int row, int col, int c = 0) const { return data[(size_t(c) * height + row) * width + col]; }
  bool empty() const { return data.empty(); }
};

// Encodes / decodes the .bin format above. Decode errors (kCorrupt) name what is wrong: a bad header,
// a size that does not match the header, NaN values.
std::string EncodeColmapMap(const FloatMap& map);
Result<FloatMap> DecodeColmapMap(const std::string& bytes);
Status WriteColmapMap(const std::filesystem::path& path, const FloatMap& map);  // atomic
Result<FloatMap> ReadColmapMap(const std::filesystem::path& path);

// One 3D point seen by several images: X in world mm, observations (image index, pixel in RigCamera's
// corner convention).
struct Track {
  Eigen::Vector3d X = Eigen::Vector3d::Zero();
  Eigen::Vector3<uint8_t> rgb = Eigen::Vector3<uint8_t>::Zero();
  std::vector<std::pair<int, Eigen::Vector2d>> observations;
};

// Writes cameras.txt / images.txt / points3D.txt of an undistorted (pinhole) workspace into `dir`:
// image i is `names[i]` taken by `cams[i]` (distortion must be zero; kInvalidArgument otherwise).
Status WriteDenseModel(const std::filesystem::path& dir, const std::vector<RigCamera>& cams,
                       const std::vector<std::string>& names, const std::vector<Track>& tracks);

}  // namespace facerig::recon
