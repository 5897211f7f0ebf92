#include "common/camera/camera_model.h"

#include <Eigen/Geometry>

#include <cmath>

namespace facerig {

Eigen::Vector2d RigCamera::Distort(const Eigen::Vector2d& p) const {
  double x = p.x(), y = p.y(), r2 = x * x + y * y;
  double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
}

Eigen::Vector2d RigCamera::Undistort(const Eigen::Vector2d& d) const {
  Eigen::Vector2d p = d;
  for (int i = 0; i < 20; ++i) p += d - Distort(p);
  return p;
}

bool RigCamera::Project(const Eigen::Vector3d& xw, Eigen::Vector2d* pixel, double* depth) const {
  Eigen::Vector3d xc = ToCamera(xw);
  if (depth) *depth = xc.z();
  if (xc.z() <= 1e-9) return false;
  Eigen::Vector2d d = Distort({xc.x() / xc.z(), xc.y() / xc.z()});
  *pixel = {fx * d.x() + cx, fy * d.y() + cy};
  return true;
}

Eigen::Vector3d RigCamera::PixelRay(const Eigen::Vector2d& px) const {
  Eigen::Vector2d n = Undistort({(px.x() - cx) / fx, (px.y() - cy) / fy});
  return (R.transpose() * Eigen::Vector3d(n.x(), n.y(), 1)).normalized();
}

RigCamera RigCamera::Scaled(double s) const {
  RigCamera c = *this;
  c.width = std::max(1, static_cast<int>(std::lround(width * s)));
  c.height = std::max(1, static_cast<int>(std::lround(height * s)));
  double sx = static_cast<double>(c.width) / width, sy = static_cast<double>(c.height) / height;
  c.fx *= sx;
  c.fy *= sy;
  c.cx *= sx;
  c.cy *= sy;
  return c;
}

}  // namespace facerig
