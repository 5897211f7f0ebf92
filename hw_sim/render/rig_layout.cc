#include "hw_sim/render/rig_layout.h"

#include <Eigen/Geometry>

#include <cmath>
#include <random>

namespace facerig::sim {

namespace {
// cam_from_world for a camera at `center` looking at `target`, world +y up, image y down.
void LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target, RigCamera* c) {
  Eigen::Vector3d z = (target - center).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d(0, 1, 0)).normalized();  // image right
  Eigen::Vector3d y = z.cross(x);                                      // image down
  c->R.row(0) = x.transpose();
  c->R.row(1) = y.transpose();
  c->R.row(2) = z.transpose();
  c->t = -c->R * center;
}
}  // namespace

std::vector<RigCamera> MakeRigCameras(const RigSpec& rig, const Eigen::Vector3d& target, uint64_t seed) {
  std::vector<RigCamera> out;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0, 1);
  int frontal = 0, side = 0;
  int n_front = 0, n_side = 0;
  for (const auto& c : rig.cameras) (c.position[0] == 'F' ? n_front : n_side)++;
  const double deg = 3.14159265358979 / 180;
  for (const CameraSpec& spec : rig.cameras) {
    const CameraModel& model = rig.ModelOf(spec);
    RigCamera c;
    c.index = spec.index;
    c.name = spec.position;
    c.serial = spec.serial;
    c.model = model.name;
    c.width = model.width_px;
    c.height = model.height_px;
    bool full_frame = model.width_px > 8000;
    double sensor_mm = full_frame ? 36.0 : 22.3, lens_mm = full_frame ? 85.0 : 50.0;
    c.fx = c.fy = lens_mm / sensor_mm * c.width;
    c.cx = 0.5 * c.width + 0.002 * c.width * n01(rng);
    c.cy = 0.5 * c.height + 0.002 * c.height * n01(rng);
    c.k1 = 0.02 * n01(rng);
    c.k2 = 0.05 * n01(rng);
    c.p1 = 2e-4 * n01(rng);
    c.p2 = 2e-4 * n01(rng);
    c.k3 = 0;
    double az, el, radius;
    if (spec.position[0] == 'F') {
      int rows = 3, per_row = std::max(1, (n_front + rows - 1) / rows);
      int row = frontal / per_row, col = frontal % per_row;
      az = per_row > 1 ? -50 + 100.0 * col / (per_row - 1) : 0;
      el = -15 + 15.0 * row;
      radius = 1000;
      ++frontal;
    } else {
      int per_row = std::max(1, (n_side + 1) / 2);
      int row = side / per_row, col = side % per_row;
      int half = (per_row + 1) / 2;
      bool left = col < half;
      int k = left ? col : col - half;
      int nk = left ? half : per_row - half;
      double a = nk > 1 ? 55 + 65.0 * k / (nk - 1) : 90;
      az = left ? -a : a;
      el = row == 0 ? -10 : 20;
      radius = 1100;
      ++side;
    }
    Eigen::Vector3d center = target + radius * Eigen::Vector3d(std::sin(az * deg) * std::cos(el * deg), std::sin(el * deg),
                                                               std::cos(az * deg) * std::cos(el * deg));
    LookAt(center, target, &c);
    out.push_back(c);
  }
  return out;
}

}  // namespace facerig::sim
