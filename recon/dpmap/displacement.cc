#include "recon/dpmap/displacement.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>

#include "common/base/huge_pages.h"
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
// The smoothed height field (see the header), held on the level-0 mesh (the TU topology): heights
// smoothed over millimetres need no finer sampling, and diffusion on the coarse mesh takes
// (edge ratio)^4 fewer vertex-steps. num_den holds, per level-0 vertex, the smoothed sum of splatted
// heights and of their weights; at a point of H with barycentrics b on (fine) triangle f the smoothed
// height is sum b'_k num_k / sum b'_k den_k with (f', b') its level-0 ancestor.
struct SmoothedHeights {
  Eigen::MatrixXd num_den;  // #V0 by 2
  const Eigen::MatrixXi* F0 = nullptr;
  int levels = 0;
  double At(int tri, Eigen::Vector3d bary, double* weight) const {
    const int t0 = CoarseAncestor(tri, &bary, levels);
    double num = 0, den = 0;
    for (int k = 0; k < 3; ++k) {
      num += bary[k] * num_den((*F0)(t0, k), 0);
      den += bary[k] * num_den((*F0)(t0, k), 1);
    }
    *weight = den;
    return den > 1e-6 ? num / den : 0.0;
  }
};

// Barycentrics of x's foot point in the plane of triangle f (unclamped; (1, 0, 0) if degenerate).
Eigen::Vector3d PlaneBarycentrics(const RowMatrix3d& V, const Eigen::MatrixXi& F, int f, const Eigen::Vector3d& x) {
  const Eigen::Vector3d a = V.row(F(f, 0)).transpose(), e1 = V.row(F(f, 1)).transpose() - a,
                        e2 = V.row(F(f, 2)).transpose() - a, q = x - a;
  const double d11 = e1.dot(e1), d12 = e1.dot(e2), d22 = e2.dot(e2), det = d11 * d22 - d12 * d12;
  if (!(det > 1e-18)) return {1, 0, 0};
  const double b1 = (d22 * e1.dot(q) - d12 * e2.dot(q)) / det, b2 = (d11 * e2.dot(q) - d12 * e1.dot(q)) / det;
  return {1 - b1 - b2, b1, b2};
}

// The height of x over the mesh (V, F) with vertex normals N at x's foot point, searched from
// triangle f: x was found along another surface's normal, so it lies up to the registration's
// tangential error (~0.3 mm, comparable with H's 0.5-1 mm triangles) away from the texel's own point
// on f. While the foot point falls outside the triangle the walk crosses the edge it lies beyond
// (adjacency A, TriangleAdjacency), at most kSteps times; the last triangle's foot point is clamped.
double HeightOver(const RowMatrix3d& V, const RowMatrix3d& N, const Eigen::MatrixXi& F, const Eigen::MatrixXi& A,
                  int f, const Eigen::Vector3d& x) {
  constexpr int kSteps = 8;
  Eigen::Vector3d b = PlaneBarycentrics(V, F, f, x);
  for (int step = 0, from = -1; step < kSteps; ++step) {
    int k = 0;
    b.minCoeff(&k);
    const int next = A(f, k);
    if (b[k] >= 0 || next < 0 || next == from) break;
    from = f;
    f = next;
    b = PlaneBarycentrics(V, F, f, x);
  }
  b = b.cwiseMax(0.0);
  b /= b.sum();
  Eigen::Vector3d p = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) {
    p += b[k] * V.row(F(f, k)).transpose();
    n += b[k] * N.row(F(f, k)).transpose();
  }
  return n.normalized().dot(x - p);
}

// S as a mesh (for inspection): the raw scan's vertices moved to the smoothed height over their
// closest base points.
Mesh SmoothedScan(const Mesh& raw, const Mesh& B, const SmoothedHeights& sh, double bound_mm, int threads) {
  SurfaceIndex base(B.V, B.F);
  Mesh S{raw.V, raw.F, {}, {}};
  ParallelFor(static_cast<int>(raw.V.rows()), [&](int i) {
    const SurfacePoint c = base.Closest(raw.V.row(i).transpose(), bound_mm);
    if (!c.found) return;
    double w = 0;
    const double hs = sh.At(c.triangle, c.bary, &w);
    if (w > 1e-6) S.V.row(i) = (c.point + hs * c.normal).transpose();
  }, threads);
  return S;
}
}  // namespace

Result<DisplacementMap> ComputeDisplacement(const Mesh& tu, const Mesh& raw, const DpmapOptions& o,
                                            const Mesh* reference, Mesh* smoothed) {
  FR_RETURN_IF_ERROR(CheckMesh(raw, "dpmap: raw scan"));
  const SurfaceIndex index(raw.V, raw.F);
  return ComputeDisplacement(tu, index, o, reference, smoothed);
}

Result<DisplacementMap> ComputeDisplacement(const Mesh& tu, const SurfaceIndex& raw_index, const DpmapOptions& o,
                                            const Mesh* reference, Mesh* smoothed) {
  FR_RETURN_IF_ERROR(o.Check());
  FR_RETURN_IF_ERROR(CheckMesh(tu, "dpmap: TU mesh"));
  if (!tu.has_uv()) return MakeError(ErrorCode::kInvalidArgument, "dpmap: the TU mesh has no UVs");
  if (reference && (reference->V.rows() != tu.V.rows() || !reference->V.allFinite())) {
    return MakeError(ErrorCode::kInvalidArgument, "dpmap: the reference surface does not match the TU mesh's topology");
  }
  auto t0 = std::chrono::steady_clock::now();
  auto lap = [&t0](const char* what) {
    auto t = std::chrono::steady_clock::now();
    Logger("recon.dpmap")->debug("{} {:.2f} s", what, std::chrono::duration<double>(t - t0).count());
    t0 = t;
  };
  // B, and H: the surface heights are measured over and smoothed on (see the header); side by side.
  Mesh B, Mref;
  ParallelFor(2, [&](int k) {
    if (k == 0) B = BaseSurface(tu, o.base_levels);
    if (k == 1 && reference) Mref = SubdivideLoop(Mesh{reference->V, tu.F, {}, {}}, o.base_levels);
  }, o.threads);
  const Mesh& H = reference ? Mref : B;
  lap("base surfaces");
  UvRaster r = RasterizeUv(B, o.size);
  lap("UV raster");
  // Row-major copies for the per-texel lookups.
  const RowMatrix3d BV = B.V, N = VertexNormals(B.V, B.F);
  const RowMatrix3d HV = reference ? RowMatrix3d(H.V) : RowMatrix3d(), NH = reference ? RowMatrix3d(VertexNormals(H.V, H.F)) : RowMatrix3d();
  const Eigen::MatrixXi HA = reference ? TriangleAdjacency(H.F) : Eigen::MatrixXi();
  const int texels = o.size * o.size;
  DisplacementMap d;
  d.size = o.size;
  d.base_levels = o.base_levels;
  d.over_reference = reference != nullptr;
  AssignHuge(&d.mm, texels, 0.f);
  AssignHuge(&d.valid, texels, char{0});
  AssignHuge(&d.filled, texels, char{0});
  AssignHuge(&d.covered, texels, char{0});
  // t_R per texel: the raw surface's signed height over B along n (NaN: no hit, another layer, or a
  // hole's edge); h: the hit's height over the reference's tangent plane at the texel (= t_R without
  // a reference).
  std::vector<float> t_raw, h_ref;
  AssignHuge(&t_raw, texels, std::numeric_limits<float>::quiet_NaN());
  if (reference) AssignHuge(&h_ref, texels, std::numeric_limits<float>::quiet_NaN());
  std::vector<float>& h = reference ? h_ref : t_raw;
  std::vector<char> edge;
  AssignHuge(&edge, texels, char{0});
  ParallelFor(o.size, [&](int y) {
    // The row's covered texels, traced together (coherent packets).
    std::vector<int> ids;
    std::vector<Eigen::Vector3d> from, dir;
    for (int x = 0; x < o.size; ++x) {
      const int i = y * o.size + x;
      if (r.tri[i] < 0) continue;
      d.covered[i] = 1;
      const Eigen::Vector3d p = r.Position(i, BV, B.F), n = r.Normal(i, N, B.F);
      ids.push_back(i);
      from.push_back(p - o.bound_mm * n);  // one ray over [-bound, +bound] along n: the first hit from below
      dir.push_back(n);
    }
    std::vector<SurfacePoint> hits;
    raw_index.Rays(from, dir, 0, 2 * o.bound_mm, &hits);
    for (size_t k = 0; k < ids.size(); ++k) {
      const SurfacePoint& hr = hits[k];
      const int i = ids[k];
      if (!hr.found || hr.normal.dot(dir[k]) < 0.5) continue;  // a surface facing elsewhere: not this skin
      t_raw[i] = static_cast<float>(hr.distance - o.bound_mm);
      edge[i] = hr.on_boundary;
      if (reference) h_ref[i] = static_cast<float>(HeightOver(HV, NH, H.F, HA, r.tri[i], hr.point));
    }
  }, o.threads);
  lap("rays");
  // S: the heights splatted onto the level-0 vertices (texel barycentrics; hole edges left out) and
  // smoothed there. Fixed row chunks, summed in order: the same result on any thread count.
  const int v0 = static_cast<int>(tu.V.rows());
  constexpr int kChunks = 16;
  std::vector<Eigen::MatrixXd> acc(kChunks, Eigen::MatrixXd::Zero(v0, 2));
  ParallelFor(kChunks, [&](int c) {
    for (int y = o.size * c / kChunks; y < o.size * (c + 1) / kChunks; ++y) {
      for (int i = y * o.size; i < (y + 1) * o.size; ++i) {
        if (std::isnan(t_raw[i]) || edge[i]) continue;
        Eigen::Vector3d b = r.bary[i].cast<double>();
        const int coarse = CoarseAncestor(r.tri[i], &b, o.base_levels);
        for (int k = 0; k < 3; ++k) {
          acc[c](tu.F(coarse, k), 0) += b[k] * h[i];
          acc[c](tu.F(coarse, k), 1) += b[k];
        }
      }
    }
  }, o.threads);
  for (int c = 1; c < kChunks; ++c) acc[0] += acc[c];
  SmoothOptions so = o.smooth;
  so.threads = o.threads;
  const Eigen::MatrixXd& V0 = reference ? reference->V : tu.V;
  const SmoothedHeights sh{SmoothField(acc[0], V0, tu.F, so), &tu.F, o.base_levels};
  lap("smoothed heights");
  // Per row: sum of B's gap from S, covered and measured texels, detail range (filled texels are
  // averages of measured ones, so the range holds for them too).
  struct RowStats {
    double gap = 0, lo = 1e9, hi = -1e9;
    int covered = 0, measured = 0;
  };
  std::vector<RowStats> rows(o.size);
  ParallelFor(o.size, [&](int y) {
    RowStats& st = rows[y];
    for (int i = y * o.size; i < (y + 1) * o.size; ++i) {
      st.covered += d.covered[i];
      if (std::isnan(t_raw[i])) continue;
      double w = 0;
      const double t_s = sh.At(r.tri[i], r.bary[i].cast<double>(), &w);
      if (w <= 1e-6) continue;  // nothing measured near enough to say where the smoothed scan is
      const double v = h[i] - t_s;
      if (std::abs(v) > o.max_detail_mm) continue;  // two different layers (lips, eyelids, ears)
      d.mm[i] = static_cast<float>(v);
      d.valid[i] = 1;
      st.gap += std::abs(t_raw[i] - v);  // B's distance from the smoothed scan
      st.lo = std::min(st.lo, double(d.mm[i]));
      st.hi = std::max(st.hi, double(d.mm[i]));
      ++st.measured;
    }
  }, o.threads);
  lap("displacement");
  int covered = 0, measured = 0;
  double gap_sum = 0;
  d.min_mm = 1e9;
  d.max_mm = -1e9;
  for (const RowStats& st : rows) {
    covered += st.covered;
    measured += st.measured;
    gap_sum += st.gap;
    d.min_mm = std::min(d.min_mm, st.lo);
    d.max_mm = std::max(d.max_mm, st.hi);
  }
  if (measured == 0) return MakeError(ErrorCode::kFailedPrecondition, "dpmap: no texel hit the scan (is the TU mesh registered to it?)");
  std::vector<char> before;
  ReserveHuge(&before, d.valid.size());
  before.assign(d.valid.begin(), d.valid.end());
  int filled = FillFromNeighbours(o.size, &d.mm, &d.valid, d.covered, o.fill_texels);
  ParallelFor(o.size, [&](int y) {
    for (int i = y * o.size; i < (y + 1) * o.size; ++i) d.filled[i] = d.valid[i] && !before[i];
  }, o.threads);
  d.valid_fraction = double(measured) / covered;
  d.filled_fraction = double(filled) / covered;
  d.gap_mean_mm = gap_sum / measured;
  lap("fill + stats");
  if (smoothed) *smoothed = SmoothedScan(Mesh{raw_index.V(), raw_index.F(), {}, {}}, H, sh, o.bound_mm, o.threads);
  return d;
}

}  // namespace facerig::recon
