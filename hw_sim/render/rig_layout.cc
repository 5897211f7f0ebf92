#include "hw_sim/render/rig_layout.h"

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "common/camera/rig_design.h"

namespace facerig::sim {

namespace {
constexpr double kDeg = 3.14159265358979323846 / 180;

// The FaceScape-like layout, for rig files without nominal poses.
Eigen::Vector3d FormulaCenter(const RigSpec& rig, const CameraSpec& spec, const Eigen::Vector3d& target) {
  int n_front = 0, n_side = 0, frontal = 0, side = 0;
  for (const auto& c : rig.cameras) {
    bool f = c.position[0] == 'F';
    (f ? n_front : n_side)++;
    if (c.index < spec.index) (f ? frontal : side)++;
  }
  double az, el, radius;
  if (spec.position[0] == 'F') {
    int rows = 3, per_row = std::max(1, (n_front + rows - 1) / rows);
    int row = frontal / per_row, col = frontal % per_row;
    az = per_row > 1 ? -50 + 100.0 * col / (per_row - 1) : 0;
    el = -15 + 15.0 * row;
    radius = 1000;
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
  }
  return target + radius * Eigen::Vector3d(std::sin(az * kDeg) * std::cos(el * kDeg), std::sin(el * kDeg),
                                           std::cos(az * kDeg) * std::cos(el * kDeg));
}

Eigen::Matrix3d SmallRotation(const Eigen::Vector3d& deg) {
  Eigen::Vector3d w = deg * kDeg;
  if (w.norm() == 0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
}
}  // namespace

std::vector<RigCamera> NominalRigCameras(const RigSpec& rig, const Eigen::Vector3d& target) {
  // A rig file without a design gets the FaceScape-like one: the formula's poses and the usual lenses.
  RigSpec design = rig;
  for (auto& [name, model] : design.models) {
    if (model.NominalFocalPx() > 0) continue;
    bool full_frame = model.width_px > 8000;
    model.lens_mm = full_frame ? 85.0 : 50.0;
    model.sensor_width_mm = full_frame ? 36.0 : 22.3;
  }
  for (CameraSpec& spec : design.cameras) {
    if (spec.nominal) continue;
    Eigen::Vector3d c = FormulaCenter(rig, spec, target);
    NominalPose p;
    for (int k = 0; k < 3; ++k) p.center_mm[k] = c(k), p.aim_mm[k] = target(k);
    spec.nominal = p;
  }
  std::vector<RigCamera> out;
  for (const CameraSpec& spec : design.cameras) out.push_back(*DesignCamera(design, spec));
  return out;
}

void Displace(const CameraDisplacement& d, RigCamera* c) {
  Eigen::Vector3d center = c->Center() + d.shift_mm;
  // Rotation about the camera's own axes: R' = dR^T R (x_cam' = dR^T x_cam).
  c->R = SmallRotation(d.rotate_deg).transpose() * c->R;
  c->t = -c->R * center;
}

std::vector<RigCamera> MakeRigCameras(const RigSpec& rig, const Eigen::Vector3d& target, uint64_t seed,
                                      const MountingTolerance& tol,
                                      const std::map<std::string, CameraDisplacement>& moved) {
  std::vector<RigCamera> out = NominalRigCameras(rig, target);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0, 1);
  for (RigCamera& c : out) {
    c.fx = c.fy = c.fx * (1 + tol.focal_fraction * n01(rng));
    c.cx += tol.principal_fraction * c.width * n01(rng);
    c.cy += tol.principal_fraction * c.height * n01(rng);
    c.k1 = tol.k1 * n01(rng);
    c.k2 = tol.k2 * n01(rng);
    c.p1 = tol.p * n01(rng);
    c.p2 = tol.p * n01(rng);
    c.k3 = 0;
    CameraDisplacement mount;
    mount.shift_mm = tol.position_mm * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    mount.rotate_deg = tol.rotation_deg * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    Displace(mount, &c);
    if (auto it = moved.find(c.name); it != moved.end()) Displace(it->second, &c);
  }
  return out;
}

}  // namespace facerig::sim
