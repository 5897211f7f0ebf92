#include "recon/dpmap/rebuild.h"

#include <cmath>

#include "recon/geom/subdivide.h"
#include "recon/geom/topology.h"

namespace facerig::recon {

bool SampleValid(const DisplacementMap& m, double u, double v, double* value) {
  const int n = m.size;
  double x = u * n - 0.5, y = (1.0 - v) * n - 0.5;
  int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  double fx = x - x0, fy = y - y0, sum = 0, wsum = 0;
  for (int dy = 0; dy <= 1; ++dy) {
    for (int dx = 0; dx <= 1; ++dx) {
      int xx = x0 + dx, yy = y0 + dy;
      if (xx < 0 || yy < 0 || xx >= n || yy >= n) continue;
      size_t i = static_cast<size_t>(yy) * n + xx;
      if (!m.valid[i]) continue;
      double w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) + 1e-9;
      sum += w * m.mm[i];
      wsum += w;
    }
  }
  if (wsum <= 0) return false;
  *value = sum / wsum;
  return true;
}

Result<Mesh> RebuildDetailed(const Mesh& tu, const DisplacementMap& map, int levels) {
  FR_RETURN_IF_ERROR(CheckMesh(tu, "rebuild: TU mesh"));
  if (!tu.has_uv()) return MakeError(ErrorCode::kInvalidArgument, "rebuild: the TU mesh has no UVs");
  if (map.size <= 0 || map.mm.size() != static_cast<size_t>(map.size) * map.size) {
    return MakeError(ErrorCode::kInvalidArgument, "rebuild: empty displacement map");
  }
  if (levels < 0 || levels > 6) return MakeError(ErrorCode::kInvalidArgument, "rebuild: levels must be in 0..6");
  Mesh B = BaseSurface(tu, map.base_levels);
  std::vector<Eigen::MatrixXd> attr{VertexNormals(B.V, B.F)};
  Mesh m = SubdivideMidpoint(B, levels, &attr);
  const std::vector<int> uv_of = FirstCornerUvs(m);
  for (int i = 0; i < m.V.rows(); ++i) {
    if (uv_of[i] < 0) continue;
    double d = 0;
    if (!SampleValid(map, m.UV(uv_of[i], 0), m.UV(uv_of[i], 1), &d)) continue;
    Eigen::RowVector3d n = attr[0].row(i);
    double l = n.norm();
    if (l > 0) m.V.row(i) += (d / l) * n;
  }
  return m;
}

}  // namespace facerig::recon
