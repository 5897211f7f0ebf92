#include "recon/scan/degrade.h"

#include "recon/geom/topology.h"

#include <Eigen/Geometry>
#include <random>

namespace facerig::recon {


Mesh Degrade(const Mesh& scan, const DegradeOptions& o, std::vector<int>* source_vertex, std::vector<int>* outliers) {
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0, o.noise_sd_mm);
  std::uniform_real_distribution<double> u01(0, 1);
  Eigen::MatrixXd N = VertexNormals(scan.V, scan.F);
  auto removed = [&](const Eigen::Vector3d& p) {
    for (const Hole& h : o.holes) {
      if ((p - h.center_mm).norm() < h.radius_mm) return true;
    }
    return o.crop_plane && o.crop_plane->head<3>().dot(p) + (*o.crop_plane)[3] < 0;
  };
  std::vector<int> keep_face;
  for (int f = 0; f < scan.F.rows(); ++f) {
    bool out = false;
    for (int k = 0; k < 3; ++k) out = out || removed(scan.V.row(scan.F(f, k)).transpose());
    if (!out) keep_face.push_back(f);
  }
  std::vector<int> new_of(scan.V.rows(), -1), src;
  Mesh m;
  m.F.resize(static_cast<int>(keep_face.size()), 3);
  for (size_t i = 0; i < keep_face.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      int v = scan.F(keep_face[i], k);
      if (new_of[v] < 0) {
        new_of[v] = static_cast<int>(src.size());
        src.push_back(v);
      }
      m.F(static_cast<int>(i), k) = new_of[v];
    }
  }
  m.V.resize(static_cast<int>(src.size()), 3);
  std::vector<int> out_list;
  for (size_t i = 0; i < src.size(); ++i) {
    Eigen::Vector3d p = scan.V.row(src[i]).transpose(), n = N.row(src[i]).transpose();
    double d = o.noise_sd_mm > 0 ? noise(rng) : 0;
    if (u01(rng) < o.outlier_fraction) {
      d += (u01(rng) < 0.5 ? -1 : 1) * (2 + 8 * u01(rng));
      out_list.push_back(static_cast<int>(i));
    }
    m.V.row(static_cast<int>(i)) = (p + d * n).transpose();
  }
  if (source_vertex) *source_vertex = src;
  if (outliers) *outliers = out_list;
  return m;
}

DegradeOptions TypicalDefects(const Eigen::MatrixXd& L, uint64_t seed) {
  DegradeOptions o;
  o.seed = seed;
  Eigen::Vector3d chin = L.row(8).transpose(), right = L.row(0).transpose(), left = L.row(16).transpose();
  Eigen::Vector3d across = (left - right).normalized();
  o.holes.push_back({chin + Eigen::Vector3d(0, -12, -18), 14});
  o.holes.push_back({right - 12 * across + Eigen::Vector3d(0, 0, -22), 12});
  o.holes.push_back({left + 12 * across + Eigen::Vector3d(0, 0, -22), 12});
  o.crop_plane = Eigen::Vector4d(0, 1, 0, -(chin.y() - 70));  // keep y >= chin.y - 70
  return o;
}

}  // namespace facerig::recon
