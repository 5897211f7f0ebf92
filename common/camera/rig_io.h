// Rig calibration files (written by hw_sim and rigd's calibration, read by recon).
//   FaceScape multi-view params.json: per view id i (0..67): "i_K" 4x4 intrinsics, "i_Rt" 3x4 [R | t]
//     world-to-camera in OpenCV's frame (t in mm), "i_distortion" [k1, k2, p1, p2, k3], "i_width",
//     "i_height", "i_valid", "i_sn" (body serial). K's principal point uses OpenCV's pixel-centre
//     convention (centre of pixel (0,0) at (0,0)), i.e. cx - 0.5 of RigCamera's.
//   COLMAP text model: cameras.txt (FULL_OPENCV: fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6, COLMAP's corner
//     convention as RigCamera), images.txt (QW QX QY QZ TX TY TZ of cam_from_world, camera id, image
//     name "<position>_<serial>.jpg"), an empty points3D.txt.
#pragma once

#include <filesystem>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"

namespace facerig {

Status WriteParamsJson(const std::filesystem::path& file, const std::vector<RigCamera>& cams);
Result<std::vector<RigCamera>> ReadParamsJson(const std::filesystem::path& file);

Status WriteColmapModel(const std::filesystem::path& dir, const std::vector<RigCamera>& cams);
Result<std::vector<RigCamera>> ReadColmapModel(const std::filesystem::path& dir);

std::string ImageName(const RigCamera& cam);  // "F00_043100001021.jpg"
// The inverse of ImageName: position and serial of "<position>_<serial>.jpg"; false for other names.
bool ParseImageName(const std::filesystem::path& file, std::string* position, std::string* serial);
// Whether camera position `position` ("F04") is chosen by `prefixes` ("F", "S0", ...); empty = all.
bool PositionChosen(const std::string& position, const std::vector<std::string>& prefixes);

}  // namespace facerig
