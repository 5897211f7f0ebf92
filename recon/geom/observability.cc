#include "recon/geom/observability.h"

#include <fmt/format.h>

#include <cmath>

#include "common/base/parallel.h"
#include "recon/geom/surface_index.h"
#include "recon/geom/topology.h"

namespace facerig::recon {

Status ObservabilityOptions::Check() const {
  if (min_views < 0 || !(max_angle_deg > 0 && max_angle_deg <= 90) || !(offset_mm >= 0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "observability: min_views >= 0, max_angle_deg in (0, 90], offset_mm >= 0");
  }
  return OkStatus();
}

Viewpoints FrontalViewpoints(const Eigen::Matrix3d& R) {
  Viewpoints v;
  for (int el = -15; el <= 15; el += 15) {
    for (int yaw = -90; yaw <= 90; yaw += 15) {
      const double e = el * M_PI / 180, a = yaw * M_PI / 180;
      const Eigen::Vector3d d(std::cos(e) * std::sin(a), std::sin(e), std::cos(e) * std::cos(a));
      v.directions.push_back(R * d);
    }
  }
  return v;
}

Result<std::vector<char>> ObservedVertices(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Viewpoints& views,
                                           const ObservabilityOptions& o, const std::vector<int>& which) {
  FR_RETURN_IF_ERROR(o.Check());
  const int n = static_cast<int>(V.rows());
  std::vector<char> seen(n, 1);
  if (o.min_views == 0) return seen;
  if (V.cols() != 3 || F.cols() != 3 || F.rows() == 0)
    return MakeError(ErrorCode::kInvalidArgument, "observability: the mesh is not #V by 3 / #F by 3");
  for (int i : which) {
    if (i < 0 || i >= n) return MakeError(ErrorCode::kInvalidArgument, "observability: a vertex index is out of range");
  }
  if (static_cast<int>(views.centres_mm.size() + views.directions.size()) < o.min_views) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("observability: {} viewpoints, fewer than the {} views asked for",
                                 views.centres_mm.size() + views.directions.size(), o.min_views));
  }
  const SurfaceIndex index(V, F);
  const Eigen::MatrixXd N = VertexNormals(V, F);
  const double cos_max = std::cos(o.max_angle_deg * M_PI / 180);
  const int m = which.empty() ? n : static_cast<int>(which.size());
  ParallelFor(m, [&](int k) {
    const int i = which.empty() ? k : which[k];
    const Eigen::Vector3d x = V.row(i).transpose(), nrm = N.row(i).transpose();
    const Eigen::Vector3d x0 = x + o.offset_mm * nrm;
    int views_seen = 0;
    auto try_view = [&](const Eigen::Vector3d& u, double t_max) {
      if (nrm.dot(u) < cos_max) return;
      if (!index.Ray(x0, u, 0, t_max).found) ++views_seen;
    };
    for (const Eigen::Vector3d& c : views.centres_mm) {
      if (views_seen >= o.min_views) break;
      const Eigen::Vector3d d = c - x0;
      const double len = d.norm();
      if (len > 0) try_view(d / len, len);
    }
    for (const Eigen::Vector3d& u : views.directions) {
      if (views_seen >= o.min_views) break;
      try_view(u, 1e7);  // beyond any scene (mm)
    }
    seen[i] = views_seen >= o.min_views;
  });
  return seen;
}

}  // namespace facerig::recon
