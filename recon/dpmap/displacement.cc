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
// The smoothed heights of the raw scan over B (see the header): each raw vertex's height over its
// closest base point is splatted onto B's vertices (barycentric weights), smoothed over B
// (normalised: smooth(h w) / smooth(w)). B is fine enough (edges ~1/4 of the TU mesh's) for the
// smoothing scale and far smaller than the raw scan. S at a point of B with barycentrics b on
// triangle f is p + h~ n with h~ = sum b_k num_k / sum b_k den_k.
struct SmoothedHeights {
  Eigen::MatrixXd num_den;                // #B.V by 2
  std::vector<SurfacePoint> hit;          // per raw vertex (S's vertices, if asked for)
  double At(const Eigen::MatrixXi& F, int tri, const Eigen::Vector3d& bary, double* weight) const {
    double num = 0, den = 0;
    for (int k = 0; k < 3; ++k) {
      num += bary[k] * num_den(F(tri, k), 0);
      den += bary[k] * num_den(F(tri, k), 1);
    }
    *weight = den;
    return den > 1e-6 ? num / den : 0.0;
  }
};

SmoothedHeights SmoothHeights(const Mesh& raw, const Mesh& B, const SurfaceIndex& base, const DpmapOptions& o) {
  const int n = static_cast<int>(raw.V.rows());
  Eigen::MatrixXd RN = VertexNormals(raw.V, raw.F);
  SmoothedHeights out;
  out.hit.resize(n);
  std::vector<double> h(n, 0.0);
  ParallelFor(n, [&](int i) {
    SurfacePoint c = base.Closest(raw.V.row(i).transpose(), o.bound_mm);
    if (!c.found || c.on_boundary || c.normal.dot(RN.row(i).transpose()) < 0.5) return;
    out.hit[i] = c;
    h[i] = (raw.V.row(i).transpose() - c.point).dot(c.normal);
  }, o.threads);
  Eigen::MatrixXd hw = Eigen::MatrixXd::Zero(B.V.rows(), 2);
  for (int i = 0; i < n; ++i) {
    if (!out.hit[i].found) continue;
    for (int k = 0; k < 3; ++k) {
      int v = B.F(out.hit[i].triangle, k);
      hw(v, 0) += out.hit[i].bary[k] * h[i];
      hw(v, 1) += out.hit[i].bary[k];
    }
  }
  SmoothOptions so = o.smooth;
  so.threads = o.threads;
  out.num_den = SmoothField(hw, B.V, B.F, so);
  return out;
}

// S as a mesh: the raw scan's vertices moved to their smoothed heights over B.
Mesh SmoothedScan(const Mesh& raw, const Mesh& B, const SmoothedHeights& sh) {
  Mesh S{raw.V, raw.F, {}, {}};
  for (int i = 0; i < raw.V.rows(); ++i) {
    const SurfacePoint& c = sh.hit[i];
    if (!c.found) continue;
    double w = 0;
    const double hs = sh.At(B.F, c.triangle, c.bary, &w);
    if (w > 1e-6) S.V.row(i) = (c.point + hs * c.normal).transpose();
  }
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
  const SmoothedHeights sh = SmoothHeights(raw, B, base_index, o);
  lap("smoothed heights");
  SurfaceIndex raw_index(raw.V, raw.F);
  lap("raw scan index");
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
      // S over this texel: the smoothed height field at the same point of B.
      double w = 0;
      const double t_s = sh.At(B.F, r.tri[i], r.bary[i].cast<double>(), &w);
      if (w <= 1e-6) continue;  // no raw vertex near enough to say where the smoothed scan is
      double v = hr.distance - o.bound_mm - t_s;
      if (std::abs(v) > o.max_detail_mm) continue;  // two different layers (lips, eyelids, ears)
      d.mm[i] = static_cast<float>(v);
      gap[i] = static_cast<float>(std::abs(t_s));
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
  if (smoothed) *smoothed = SmoothedScan(raw, B, sh);
  return d;
}

}  // namespace facerig::recon
