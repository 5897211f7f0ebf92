#include "recon/scan/despike.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "common/base/parallel.h"
#include "common/base/stats.h"
#include "recon/geom/topology.h"

namespace facerig::recon {

Status DespikeOptions::Check() const {
  if (!(min_offset_mm > 0) || !(edge_ratio > 0) || !(mad_factor > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "despike: thresholds must be > 0");
  }
  return OkStatus();
}

Result<DespikeResult> RemoveSpikes(Mesh scan, const DespikeOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  FR_RETURN_IF_ERROR(CheckMesh(scan, "despike: scan"));
  const int n = static_cast<int>(scan.V.rows());
  const Eigen::MatrixXd N = VertexNormals(scan.V, scan.F);
  const auto ring = VertexNeighbours(n, scan.F);
  // o_i and l_i per vertex (NaN: fewer than 3 neighbours, no verdict).
  std::vector<double> offset(n, std::nan("")), edge(n, 0);
  ParallelFor(n, [&](int i) {
    const auto& nb = ring[i];
    if (nb.size() < 3) return;
    std::vector<double> c[3];
    for (int k : nb) {
      for (int d = 0; d < 3; ++d) c[d].push_back(scan.V(k, d));
    }
    const Eigen::RowVector3d med(UpperMedianInPlace(&c[0]), UpperMedianInPlace(&c[1]), UpperMedianInPlace(&c[2]));
    offset[i] = N.row(i).dot(scan.V.row(i) - med);
    double len = 0;  // the ring's own size (a spike's edges to the ring are as long as the spike)
    for (int k : nb) len += (scan.V.row(k) - med).norm();
    edge[i] = len / nb.size();
  });
  std::vector<double> abs_off;
  abs_off.reserve(n);
  for (double v : offset) {
    if (!std::isnan(v)) abs_off.push_back(std::abs(v));
  }
  const double mad_sd = 1.4826 * UpperMedianInPlace(&abs_off);
  DespikeResult r;
  std::vector<char> spike(n, 0);
  for (int i = 0; i < n; ++i) {
    if (std::isnan(offset[i])) continue;
    const double limit = std::max({o.min_offset_mm, o.edge_ratio * edge[i], o.mad_factor * mad_sd});
    if (std::abs(offset[i]) > limit) {
      spike[i] = 1;
      r.spikes.push_back(i);
    }
  }
  if (!r.spikes.empty()) {
    // Kept triangles moved to the front in place (row kept <= row f).
    const bool uv = scan.FUV.rows() == scan.F.rows();
    int kept = 0;
    for (int f = 0; f < scan.F.rows(); ++f) {
      if (spike[scan.F(f, 0)] || spike[scan.F(f, 1)] || spike[scan.F(f, 2)]) continue;
      scan.F.row(kept) = scan.F.row(f);
      if (uv) scan.FUV.row(kept) = scan.FUV.row(f);
      ++kept;
    }
    if (kept == 0)
      return MakeError(ErrorCode::kInvalidArgument,
                       "despike: every triangle of the scan touches a spike");
    r.triangles_removed = static_cast<int>(scan.F.rows()) - kept;
    scan.F.conservativeResize(kept, 3);
    if (uv) scan.FUV.conservativeResize(kept, 3);
  }
  r.mesh = std::move(scan);
  return r;
}

}  // namespace facerig::recon
