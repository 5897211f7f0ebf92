#include "recon/dpmap/displacement.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>

#include "common/base/parallel.h"
#include "recon/geom/subdivide.h"
#include "recon/geom/surface_index.h"
#include "recon/uvmap/uv_raster.h"

namespace facerig::recon {

Status DpmapOptions::Check() const {
  if (size < 16 || size > 16384) return MakeError(ErrorCode::kInvalidArgument, "dpmap: size must be in 16..16384");
  if (!(bound_mm > 0)) return MakeError(ErrorCode::kInvalidArgument, "dpmap: bound_mm must be > 0");
  if (!(smooth.scale_mm > 0)) return MakeError(ErrorCode::kInvalidArgument, "dpmap: smooth.scale_mm must be > 0");
  if (base_levels < 0 || base_levels > 4) return MakeError(ErrorCode::kInvalidArgument, "dpmap: base_levels must be in 0..4");
  if (fill_texels < 0) return MakeError(ErrorCode::kInvalidArgument, "dpmap: fill_texels must be >= 0");
  return OkStatus();
}

Mesh BaseSurface(const Mesh& tu, int base_levels) { return SubdivideButterfly(tu, base_levels); }

namespace {
// S: the raw scan with its heights over B smoothed (see the header).
Mesh SmoothedScan(const Mesh& raw, const SurfaceIndex& base, const DpmapOptions& o) {
  const int n = static_cast<int>(raw.V.rows());
  // Columns: height * weight, weight (normalised smoothing: vertices without a trustworthy base
  // point, e.g. inside the lips or on the other side of a fold, carry no height).
  Eigen::MatrixXd hw = Eigen::MatrixXd::Zero(n, 2);
  Eigen::MatrixXd C = raw.V, N = Eigen::MatrixXd::Zero(n, 3);
  Eigen::MatrixXd RN = VertexNormals(raw.V, raw.F);
  std::vector<char> has(n, 0);
  ParallelFor(n, [&](int i) {
    SurfacePoint c = base.Closest(raw.V.row(i).transpose(), o.bound_mm);
    if (!c.found || c.on_boundary || c.normal.dot(RN.row(i).transpose()) < 0.5) return;
    has[i] = 1;
    C.row(i) = c.point.transpose();
    N.row(i) = c.normal.transpose();
    hw(i, 0) = (raw.V.row(i) - C.row(i)).dot(N.row(i));
    hw(i, 1) = 1;
  }, o.threads);
  SmoothOptions so = o.smooth;
  so.threads = o.threads;
  Eigen::MatrixXd hs = SmoothField(hw, raw.V, raw.F, so);
  Mesh S{raw.V, raw.F, {}, {}};
  for (int i = 0; i < n; ++i) {
    if (has[i] && hs(i, 1) > 0.2) S.V.row(i) = C.row(i) + (hs(i, 0) / hs(i, 1)) * N.row(i);
  }

  return S;
}
}  // namespace

Result<DisplacementMap> ComputeDisplacement(const Mesh& tu, const Mesh& raw, const DpmapOptions& o, Mesh* smoothed) {
  if (Status s = o.Check(); !s.ok()) return s.error();
  if (Status s = CheckMesh(tu, "dpmap: TU mesh"); !s.ok()) return s.error();
  if (Status s = CheckMesh(raw, "dpmap: raw scan"); !s.ok()) return s.error();
  if (!tu.has_uv()) return MakeError(ErrorCode::kInvalidArgument, "dpmap: the TU mesh has no UVs");
  Mesh B = BaseSurface(tu, o.base_levels);
  SurfaceIndex base_index(B.V, B.F);
  Mesh S = SmoothedScan(raw, base_index, o);
  SurfaceIndex raw_index(raw.V, raw.F), smooth_index(S.V, S.F);
  UvRaster r = RasterizeUv(B, o.size);
  Eigen::MatrixXd N = VertexNormals(B.V, B.F);
  const int texels = o.size * o.size;
  DisplacementMap d;
  d.size = o.size;
  d.base_levels = o.base_levels;
  d.mm.assign(texels, 0.f);
  d.valid.assign(texels, 0);
  d.filled.assign(texels, 0);
  d.covered.assign(texels, 0);
  std::vector<float> gap(texels, 0.f);
  // Rows in parallel; per surface the hit nearest p along +-n (two rays).
  ParallelFor(o.size, [&](int y) {
    for (int x = 0; x < o.size; ++x) {
      const int i = y * o.size + x;
      if (r.tri[i] < 0) continue;
      d.covered[i] = 1;
      Eigen::Vector3d p = r.Position(i, B.V, B.F), n = r.Normal(i, N, B.F);
      SurfacePoint hr = raw_index.RayBothWays(p, n, o.bound_mm);
      if (!hr.found || hr.normal.dot(n) < 0.5) continue;  // a surface facing elsewhere: not this skin
      SurfacePoint hs = smooth_index.RayBothWays(p, n, o.bound_mm);
      if (!hs.found || hs.normal.dot(n) < 0.5) continue;
      double v = hr.distance - hs.distance;
      if (std::abs(v) > o.max_detail_mm) continue;  // two different layers (lips, eyelids, ears)
      d.mm[i] = static_cast<float>(v);
      gap[i] = static_cast<float>(std::abs(hs.distance));
      d.valid[i] = 1;
    }
  }, o.threads);
  int covered = 0, measured = 0;
  double gap_sum = 0;
  for (int i = 0; i < texels; ++i) {
    covered += d.covered[i];
    if (d.valid[i]) {
      ++measured;
      gap_sum += gap[i];
    }
  }
  if (measured == 0) return MakeError(ErrorCode::kFailedPrecondition, "dpmap: no texel hit the scan (is the TU mesh registered to it?)");
  std::vector<char> before = d.valid;
  int filled = FillFromNeighbours(o.size, &d.mm, &d.valid, d.covered, o.fill_texels);
  for (int i = 0; i < texels; ++i) d.filled[i] = d.valid[i] && !before[i];
  d.valid_fraction = double(measured) / covered;
  d.filled_fraction = double(filled) / covered;
  d.gap_mean_mm = gap_sum / measured;
  d.min_mm = 1e9;
  d.max_mm = -1e9;
  for (int i = 0; i < texels; ++i) {
    if (!d.valid[i]) continue;
    d.min_mm = std::min(d.min_mm, double(d.mm[i]));
    d.max_mm = std::max(d.max_mm, double(d.mm[i]));
  }
  if (smoothed) *smoothed = std::move(S);
  return d;
}

}  // namespace facerig::recon
