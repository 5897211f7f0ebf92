#include "common/camera/rig_design.h"

#include <Eigen/Geometry>

namespace facerig {

void LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target, RigCamera* c) {
  Eigen::Vector3d z = (target - center).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d(0, 1, 0)).normalized();  // image right
  Eigen::Vector3d y = z.cross(x);                                      // image down
  c->R.row(0) = x.transpose();
  c->R.row(1) = y.transpose();
  c->R.row(2) = z.transpose();
  c->t = -c->R * center;
}

std::optional<RigCamera> DesignCamera(const RigSpec& rig, const CameraSpec& spec) {
  const CameraModel& model = rig.ModelOf(spec);
  if (!spec.nominal || model.NominalFocalPx() <= 0) return std::nullopt;
  RigCamera c;
  c.index = spec.index;
  c.name = spec.position;
  c.serial = spec.serial;
  c.model = model.name;
  c.width = model.width_px;
  c.height = model.height_px;
  c.fx = c.fy = model.NominalFocalPx();
  c.cx = 0.5 * c.width;
  c.cy = 0.5 * c.height;
  LookAt(Eigen::Vector3d(spec.nominal->center_mm), Eigen::Vector3d(spec.nominal->aim_mm), &c);
  return c;
}

}  // namespace facerig
