#include "hw_sim/render/target.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <vector>

namespace facerig::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;

uint64_t Mix(uint64_t x) {
  x ^= x >> 33;
  x *= 0xff51afd7ed558ccdULL;
  x ^= x >> 33;
  x *= 0xc4ceb9fe1a85ec53ULL;
  x ^= x >> 33;
  return x;
}

double Lattice(int64_t i, int64_t j, int64_t k, uint64_t seed) {
  uint64_t h = Mix(seed ^ Mix(static_cast<uint64_t>(i) * 0x9E3779B97F4A7C15ULL ^
                              Mix(static_cast<uint64_t>(j) * 0xC2B2AE3D27D4EB4FULL ^
                                  static_cast<uint64_t>(k) * 0x165667B19E3779F9ULL)));
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);
}

// Trilinear value noise in [0, 1] with cells of `cell` mm.
double ValueNoise(const Eigen::Vector3d& p, double cell, uint64_t seed) {
  Eigen::Vector3d q = p / cell;
  double fx = std::floor(q.x()), fy = std::floor(q.y()), fz = std::floor(q.z());
  auto i = static_cast<int64_t>(fx), j = static_cast<int64_t>(fy), k = static_cast<int64_t>(fz);
  double a = q.x() - fx, b = q.y() - fy, c = q.z() - fz;
  // Smoothstep weights: no creases at cell faces.
  a = a * a * (3 - 2 * a);
  b = b * b * (3 - 2 * b);
  c = c * c * (3 - 2 * c);
  double v = 0;
  for (int dz = 0; dz < 2; ++dz)
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx)
        v += (dx ? a : 1 - a) * (dy ? b : 1 - b) * (dz ? c : 1 - c) * Lattice(i + dx, j + dy, k + dz, seed);
  return v;
}

// Icosphere of unit radius, `levels` subdivisions.
void Icosphere(int levels, Eigen::MatrixXd* V, Eigen::MatrixXi* F) {
  const double t = (1 + std::sqrt(5.0)) / 2;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                                    {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (auto& x : v) x.normalize();
  std::vector<Eigen::Vector3i> f = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                                    {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                                    {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return mid[key] = static_cast<int>(v.size()) - 1;
    };
    std::vector<Eigen::Vector3i> g;
    g.reserve(f.size() * 4);
    for (const auto& tri : f) {
      int ab = midpoint(tri[0], tri[1]), bc = midpoint(tri[1], tri[2]), ca = midpoint(tri[2], tri[0]);
      g.push_back({tri[0], ab, ca});
      g.push_back({tri[1], bc, ab});
      g.push_back({tri[2], ca, bc});
      g.push_back({ab, bc, ca});
    }
    f = std::move(g);
  }
  V->resize(static_cast<Eigen::Index>(v.size()), 3);
  for (size_t i = 0; i < v.size(); ++i) V->row(static_cast<Eigen::Index>(i)) = v[i].transpose();
  F->resize(static_cast<Eigen::Index>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i) F->row(static_cast<Eigen::Index>(i)) = f[i].transpose();
}
}  // namespace

TargetScene::TargetScene(const CalibrationTarget& spec, const Eigen::Vector3d& aim, int pose, uint64_t seed,
                         const TargetPlacement& pl)
    : pose_(pose) {
  std::mt19937_64 rng(Mix(seed * 0x51ED27ULL + 7));  // the object itself: one per rig
  std::normal_distribution<double> n01(0, 1);
  radius_ = spec.radius_mm + pl.radius_sd_mm * n01(rng);
  pattern_seed_ = rng();
  std::uniform_real_distribution<double> uniform(0, 2 * kPi);
  const double spin0 = uniform(rng);  // how the operator first set it down
  std::mt19937_64 place(Mix(seed * 0x9E3779B1ULL + static_cast<uint64_t>(pose) + 1));  // this placement
  const double move = pose == 0 ? pl.position_sd_mm : pl.move_sd_mm;
  center_ = aim + move * Eigen::Vector3d(n01(place), n01(place), n01(place));
  double spin = spin0 + (pose == 0 ? 0.0 : pl.turn_sd_deg * kPi / 180 * n01(place));
  Eigen::Vector3d tilt_axis(n01(place), 0, n01(place));
  double tilt = pl.tilt_sd_deg * kPi / 180 * n01(place);
  R_ = (Eigen::AngleAxisd(tilt, tilt_axis.normalized()) * Eigen::AngleAxisd(spin, Eigen::Vector3d::UnitY()))
           .toRotationMatrix();

  // About 2 mm edges: a sagitta of e^2 / 8r, about 0.005 mm at r = 120 mm.
  int levels = std::clamp(static_cast<int>(std::floor(std::log2(radius_ * 1.1 / 2.0))), 3, 8);
  Eigen::MatrixXd U;
  Eigen::MatrixXi F;
  Icosphere(levels, &U, &F);
  // Longitude / latitude per triangle corner in the target frame (polar axis = local y); a triangle
  // across the longitude seam gets its corners unwrapped (the albedo is periodic in u).
  Eigen::MatrixXd uv(F.rows() * 3, 2);
  Eigen::MatrixXi FT(F.rows(), 3);
  for (Eigen::Index t = 0; t < F.rows(); ++t) {
    double u[3], v[3];
    for (int c = 0; c < 3; ++c) {
      Eigen::Vector3d d = U.row(F(t, c)).transpose();
      u[c] = std::atan2(d.z(), d.x()) / (2 * kPi);
      v[c] = std::asin(std::clamp(d.y(), -1.0, 1.0)) / kPi;
    }
    double umax = std::max({u[0], u[1], u[2]});
    for (int c = 0; c < 3; ++c) {
      if (umax - u[c] > 0.5) u[c] += 1;
      uv.row(t * 3 + c) << u[c], v[c];
      FT(t, c) = static_cast<int>(t * 3 + c);
    }
  }
  Eigen::MatrixXd V = (radius_ * U * R_.transpose()).rowwise() + center_.transpose();
  Eigen::MatrixXd N = U * R_.transpose();
  mesh_.Append(V, F, FT, uv, Material::kSkin, &N);
  const double r = radius_;
  const uint64_t ps = pattern_seed_;
  renderer_ = std::make_unique<Renderer>(&mesh_, [r, ps](double u, double v) {
    double lon = u * 2 * kPi, lat = v * kPi;
    Eigen::Vector3d p =
        r * Eigen::Vector3d(std::cos(lat) * std::cos(lon), std::sin(lat), std::cos(lat) * std::sin(lon));
    double n = 0.5 * ValueNoise(p, 12, ps) + 0.3 * ValueNoise(p, 6, ps + 1) + 0.2 * ValueNoise(p, 3, ps + 2);
    double s = 0.5 + 0.5 * std::tanh(6 * (n - 0.5));  // contrast-stretched speckle
    double a = 0.04 + 0.8 * s;
    return Eigen::Vector3d(a, a * 0.97, a * 0.93);
  });
}

}  // namespace facerig::sim
