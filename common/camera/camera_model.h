// A calibrated rig camera in OpenCV's convention.
//   x_cam = R * x_world + t          (cam_from_world; mm; camera looks down +z, x right, y down)
//   (x, y) = (x_cam / z, y_cam / z), r^2 = x^2 + y^2
//   x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
//   y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
//   u = fx x_d + cx,  v = fy y_d + cy     (pixels; pixel centres at integer + 0.5 ... see below)
// Pixel convention: (0, 0) is the top-left corner of the top-left pixel, so its centre is (0.5, 0.5),
// as in COLMAP. FaceScape's params.json and OpenCV put the centre of pixel (0, 0) at (0, 0): the
// exports shift cx, cy by 0.5 (see rig_io.h).
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>


namespace facerig {

struct RigCamera {
  int index = 0;
  std::string name;     // position, "F00"
  std::string serial;
  std::string model;
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;  // pixels, corner convention
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // cam_from_world rotation
  Eigen::Vector3d t = Eigen::Vector3d::Zero();      // cam_from_world translation, mm

  Eigen::Vector3d ToCamera(const Eigen::Vector3d& x_world) const { return R * x_world + t; }
  Eigen::Vector3d Center() const { return -R.transpose() * t; }
  // Normalized (x, y) -> distorted normalized.
  Eigen::Vector2d Distort(const Eigen::Vector2d& xy) const;
  // Inverse of Distort by fixed-point iteration (20 steps; exact to ~1e-12 for rig lenses).
  Eigen::Vector2d Undistort(const Eigen::Vector2d& xy_d) const;
  // Pixel of a world point; false if behind the camera.
  bool Project(const Eigen::Vector3d& x_world, Eigen::Vector2d* pixel, double* depth = nullptr) const;
  // World-space unit direction of the ray through `pixel`.
  Eigen::Vector3d PixelRay(const Eigen::Vector2d& pixel) const;
  // A copy scaled for an image `scale` times the size (intrinsics scale, distortion does not).
  RigCamera Scaled(double scale) const;
  bool HasDistortion() const { return k1 != 0 || k2 != 0 || p1 != 0 || p2 != 0 || k3 != 0; }
};

}  // namespace facerig
