#include "recon/dpmap/displacement.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>

#include "common/base/log.h"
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
// S: the raw scan with its heights over B smoothed (see the header). The heights are splatted onto B's
// vertices (barycentric weights of each raw vertex's closest point), smoothed over B (normalised:
// smooth(h w) / smooth(w)), and read back at the same barycentric points: B is fine enough (its edges
// are ~1/4 of the TU mesh's) for the smoothing scale, and far smaller than the raw scan.
Mesh SmoothedScan(const Mesh& raw, const Mesh& B, const SurfaceIndex& base, const DpmapOptions& o) {
  const int n = static_cast<int>(raw.V.rows());
  Eigen::MatrixXd RN = VertexNormals(raw.V, raw.F);
  std::vector<SurfacePoint> hit(n);
  std::vector<double> h(n, 0.0);
  ParallelFor(n, [&](int i) {
    SurfacePoint c = base.Closest(raw.V.row(i).transpose(), o.bound_mm);
    if (!c.found || c.on_boundary || c.normal.dot(RN.row(i).transpose()) < 0.5) return;
    hit[i] = c;
    h[i] = (raw.V.row(i).transpose() - c.point).dot(c.normal);
  }, o.threads);
  Eigen::MatrixXd hw = Eigen::MatrixXd::Zero(B.V.rows(), 2);
  for (int i = 0; i < n; ++i) {
    if (!hit[i].found) continue;
    for (int k = 0; k < 3; ++k) {
      int v = B.F(hit[i].triangle, k);
      hw(v, 0) += hit[i].bary[k] * h[i];
      hw(v, 1) += hit[i].bary[k];
    }
  }
  SmoothOptions so = o.smooth;
  so.threads = o.threads;
  Eigen::MatrixXd hs = SmoothField(hw, B.V, B.F, so);
  Mesh S{raw.V, raw.F, {}, {}};
  ParallelFor(n, [&](int i) {
    if (!hit[i].found) return;
    double num = 0, den = 0;
    for (int k = 0; k < 3; ++k) {
      int v = B.F(hit[i].triangle, k);
      num += hit[i].bary[k] * hs(v, 0);
      den += hit[i].bary[k] * hs(v, 1);
    }
    if (den > 1e-6) S.V.row(i) = (hit[i].point + (num / den) * hit[i].normal).transpose();
  }, o.threads);
  return S;
}
}  // namespace

Result<DisplacementMap> ComputeDisplacement(const Mesh& tu, const Mesh& raw, const DpmapOptions& o, Mesh* smoothed) {
  if (Status s = o.Check(); !s.ok()) return s.error();
  if (Status s = CheckMesh(tu, "dpmap: TU mesh"); !s.ok()) return s.error();
  if (Status s = CheckMesh(raw, "dpmap: raw scan"); !s.ok()) return s.error();
  if (!tu.has_uv()) return MakeError(ErrorCode::kInvalidArgument, "dpmap: the TU mesh has no UVs");
  auto t0 = std::chrono::steady_clock::now();
  auto lap = [&t0](const char* what) {
    auto t = std::chrono::steady_clock::now();
    Logger("recon")->debug("dpmap: {} {:.2f} s", what, std::chrono::duration<double>(t - t0).count());
    t0 = t;
  };
  Mesh B = BaseSurface(tu, o.base_levels);
  SurfaceIndex base_index(B.V, B.F);
  lap("base surface + index");
  Mesh S = SmoothedScan(raw, B, base_index, o);
  lap("smoothed scan");
  SurfaceIndex raw_index(raw.V, raw.F), smooth_index(S.V, S.F);
  lap("raw + smoothed indexes");
  UvRaster r = RasterizeUv(B, o.size);
  lap("UV raster");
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
  // Rows in parallel.
  ParallelFor(o.size, [&](int y) {
    for (int x = 0; x < o.size; ++x) {
      const int i = y * o.size + x;
      if (r.tri[i] < 0) continue;
      d.covered[i] = 1;
      Eigen::Vector3d p = r.Position(i, B.V, B.F), n = r.Normal(i, N, B.F);
      // One ray per surface over [-bound, +bound] along n: the first hit from below.
      const Eigen::Vector3d from = p - o.bound_mm * n;
      SurfacePoint hr = raw_index.Ray(from, n, 0, 2 * o.bound_mm);
      if (!hr.found || hr.normal.dot(n) < 0.5) continue;  // a surface facing elsewhere: not this skin
      SurfacePoint hs = smooth_index.Ray(from, n, 0, 2 * o.bound_mm);
      if (!hs.found || hs.normal.dot(n) < 0.5) continue;
      hs.distance -= o.bound_mm;
      double v = hr.distance - o.bound_mm - hs.distance;
      if (std::abs(v) > o.max_detail_mm) continue;  // two different layers (lips, eyelids, ears)
      d.mm[i] = static_cast<float>(v);
      gap[i] = static_cast<float>(std::abs(hs.distance));
      d.valid[i] = 1;
    }
  }, o.threads);
  lap("rays");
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
  lap("fill + stats");
  if (smoothed) *smoothed = std::move(S);
  return d;
}

}  // namespace facerig::recon
