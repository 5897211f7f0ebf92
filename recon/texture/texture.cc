#include "recon/texture/texture.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "common/base/parallel.h"
#include "common/base/stats.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "common/image/srgb.h"
#include "recon/dpmap/displacement.h"
#include "recon/geom/topology.h"
#include "recon/uvmap/uv_raster.h"

namespace facerig::recon {

Status TextureOptions::Check() const {
  if (size < 16 || size > 16384) return MakeError(ErrorCode::kInvalidArgument, "texture: size must be in 16..16384");
  if (base_levels < 0 || base_levels > 4) return MakeError(ErrorCode::kInvalidArgument, "texture: base_levels must be in 0..4");
  if (!(min_cos >= 0 && min_cos < 1) || angle_power < 0 || !(depth_tolerance_mm > 0) || fill_texels < 0 ||
      gain_grid < 8 || gain_iterations < 1 || min_gain_samples < 1) {
    return MakeError(ErrorCode::kInvalidArgument, "texture: options out of range");
  }
  return OkStatus();
}

std::vector<float> DepthBuffer(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const RigCamera& cam, int w, int h) {
  std::vector<float> z(static_cast<size_t>(w) * h, std::numeric_limits<float>::infinity());
  std::vector<Eigen::Vector3d> P(V.rows());  // pixel x, y, depth (z <= 0: behind)
  for (int i = 0; i < V.rows(); ++i) {
    Eigen::Vector2d px;
    double d = 0;
    P[i] = cam.Project(V.row(i).transpose(), &px, &d) ? Eigen::Vector3d(px.x(), px.y(), d) : Eigen::Vector3d(0, 0, -1);
  }
  for (int f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d &a = P[F(f, 0)], &b = P[F(f, 1)], &c = P[F(f, 2)];
    if (a.z() <= 0 || b.z() <= 0 || c.z() <= 0) continue;
    double det = (b.x() - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (b.y() - a.y());
    if (std::abs(det) < 1e-12) continue;
    int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
    int x1 = std::min(w - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
    int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
    int y1 = std::min(h - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        double px = x + 0.5, py = y + 0.5;  // pixel centres (corner convention)
        double l1 = ((px - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (py - a.y())) / det;
        double l2 = ((b.x() - a.x()) * (py - a.y()) - (px - a.x()) * (b.y() - a.y())) / det;
        double l0 = 1 - l1 - l2;
        if (l0 < 0 || l1 < 0 || l2 < 0) continue;
        float d = static_cast<float>(l0 * a.z() + l1 * b.z() + l2 * c.z());
        float& zz = z[static_cast<size_t>(y) * w + x];
        zz = std::min(zz, d);
      }
    }
  }
  return z;
}

namespace {
Eigen::Vector3d Bilinear(const Photo& p, double x, double y) {
  x -= 0.5;
  y -= 0.5;  // corner convention -> pixel-centre grid
  int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  double fx = x - x0, fy = y - y0;
  Eigen::Vector3d out = Eigen::Vector3d::Zero();
  for (int dy = 0; dy <= 1; ++dy) {
    for (int dx = 0; dx <= 1; ++dx) {
      int xx = std::clamp(x0 + dx, 0, p.width - 1), yy = std::clamp(y0 + dy, 0, p.height - 1);
      const uint8_t* c = &p.rgb[(static_cast<size_t>(yy) * p.width + xx) * 3];
      out += (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * Eigen::Vector3d(c[0], c[1], c[2]);
    }
  }
  return out;
}
}  // namespace

namespace {
// A camera's view of one texel: its weight and colour (the photos' encoding, 0..255).
struct TexelView {
  int camera;
  double weight;
  Eigen::Vector3d colour;
};
using ObserveFn = std::function<void(int texel, std::vector<TexelView>* views)>;

// The per-camera, per-channel gains of the header, from a grid of texels seen by several cameras.
void EstimateGains(const TextureOptions& o, const UvRaster& r, const ObserveFn& observe, TextureMap* t) {
  const int ncam = static_cast<int>(t->camera_gain.size());
  const int stride = std::max(1, o.size / o.gain_grid);
  struct Group {
    std::vector<int> camera;
    std::vector<Eigen::Vector3d> y;  // log linear colour
  };
  const int rows = (o.size + stride - 1) / stride;
  std::vector<std::vector<Group>> per_row(rows);
  ParallelFor(rows, [&](int ry) {
    std::vector<TexelView> views;
    const int y = ry * stride;
    for (int x = 0; x < o.size; x += stride) {
      const int i = y * o.size + x;
      if (r.tri[i] < 0) continue;
      observe(i, &views);
      Group g;
      for (const TexelView& v : views) {
        // Clipped or nearly black values say nothing about the gain.
        if (v.colour.minCoeff() < 8 || v.colour.maxCoeff() > 247) continue;
        Eigen::Vector3d lin;
        for (int k = 0; k < 3; ++k) lin[k] = std::log(SrgbToLinear(v.colour[k] / 255));
        g.camera.push_back(v.camera);
        g.y.push_back(lin);
      }
      if (g.camera.size() >= 2) per_row[ry].push_back(std::move(g));
    }
  }, o.threads);
  std::vector<Group> groups;
  for (auto& row : per_row) {
    for (auto& g : row) groups.push_back(std::move(g));
  }
  for (const Group& g : groups) {
    for (int c : g.camera) ++t->gain_samples[c];
  }
  std::vector<Eigen::Vector3d> lg(ncam, Eigen::Vector3d::Zero());
  std::vector<Eigen::Vector3d> a(groups.size());
  std::vector<std::vector<double>> res(ncam);
  for (int it = 0; it < o.gain_iterations; ++it) {
    ParallelFor(static_cast<int>(groups.size()), [&](int k) {
      // The texel's value: the median over its views (a highlight in one view must not move it).
      std::vector<double> col(groups[k].camera.size());
      for (int ch = 0; ch < 3; ++ch) {
        for (size_t j = 0; j < col.size(); ++j) col[j] = groups[k].y[j][ch] - lg[groups[k].camera[j]][ch];
        a[k][ch] = MedianInPlace(&col);
      }
    }, o.threads);
    for (int ch = 0; ch < 3; ++ch) {
      for (auto& v : res) v.clear();
      for (size_t k = 0; k < groups.size(); ++k) {
        for (size_t j = 0; j < groups[k].camera.size(); ++j) {
          res[groups[k].camera[j]].push_back(groups[k].y[j][ch] - a[k][ch]);
        }
      }
      double mean = 0;
      int used = 0;
      for (int c = 0; c < ncam; ++c) {
        if (t->gain_samples[c] < o.min_gain_samples) continue;
        lg[c][ch] = MedianInPlace(&res[c]);
        mean += lg[c][ch];
        ++used;
      }
      if (used == 0) return;
      mean /= used;
      for (int c = 0; c < ncam; ++c) {
        if (t->gain_samples[c] >= o.min_gain_samples) lg[c][ch] -= mean;
      }
    }
  }
  for (int c = 0; c < ncam; ++c) {
    t->camera_gain[c] = t->gain_samples[c] >= o.min_gain_samples ? Eigen::Vector3d(lg[c].array().exp()) : Eigen::Vector3d::Ones();
  }
}
}  // namespace

Result<TextureMap> ComputeTexture(const Mesh& tu, const std::vector<Photo>& photos, const TextureOptions& o,
                                  const Mesh* occluder) {
  FR_RETURN_IF_ERROR(o.Check());
  FR_RETURN_IF_ERROR(CheckMesh(tu, "texture: TU mesh"));
  if (!tu.has_uv()) return MakeError(ErrorCode::kInvalidArgument, "texture: the TU mesh has no UVs");
  if (photos.empty()) return MakeError(ErrorCode::kInvalidArgument, "texture: no photos");
  for (size_t c = 0; c < photos.size(); ++c) {
    const Photo& p = photos[c];
    if (p.width <= 0 || p.height <= 0 || p.rgb.size() != static_cast<size_t>(p.width) * p.height * 3) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("texture: photo {} has no pixels", c));
    }
  }
  Mesh B = BaseSurface(tu, o.base_levels);
  const Mesh& occ = occluder ? *occluder : B;
  std::vector<std::vector<float>> depth(photos.size());
  ParallelFor(static_cast<int>(photos.size()), [&](int c) {
    depth[c] = DepthBuffer(occ.V, occ.F, photos[c].camera, photos[c].width, photos[c].height);
  }, o.threads);
  UvRaster r = RasterizeUv(B, o.size);
  Eigen::MatrixXd N = VertexNormals(B.V, B.F);
  const int texels = o.size * o.size;
  TextureMap t;
  t.size = o.size;
  t.rgb.assign(static_cast<size_t>(texels) * 3, 0);
  t.valid.assign(texels, 0);
  t.views.assign(texels, 0);
  // The cameras that see texel i.
  const ObserveFn observe = [&](int i, std::vector<TexelView>* out) {
    out->clear();
    Eigen::Vector3d p = r.Position(i, B.V, B.F), n = r.Normal(i, N, B.F);
    for (size_t c = 0; c < photos.size(); ++c) {
      const Photo& ph = photos[c];
      Eigen::Vector3d to = ph.camera.Center() - p;
      double cosv = n.dot(to) / to.norm();
      if (cosv < o.min_cos) continue;
      Eigen::Vector2d px;
      double z = 0;
      if (!ph.camera.Project(p, &px, &z)) continue;
      if (px.x() < 0.5 || px.y() < 0.5 || px.x() > ph.width - 0.5 || px.y() > ph.height - 0.5) continue;
      int ix = std::min(ph.width - 1, static_cast<int>(px.x())), iy = std::min(ph.height - 1, static_cast<int>(px.y()));
      if (z > depth[c][static_cast<size_t>(iy) * ph.width + ix] + o.depth_tolerance_mm) continue;  // occluded
      out->push_back({static_cast<int>(c), std::pow(cosv, o.angle_power), Bilinear(ph, px.x(), px.y())});
    }
  };
  t.camera_gain.assign(photos.size(), Eigen::Vector3d::Ones());
  t.gain_samples.assign(photos.size(), 0);
  if (o.exposure_compensation && photos.size() > 1) EstimateGains(o, r, observe, &t);
  std::vector<float> colour(static_cast<size_t>(texels) * 3, 0.f);
  std::vector<char> covered(texels, 0);
  ParallelFor(o.size, [&](int y) {
    std::vector<TexelView> seen;
    for (int x = 0; x < o.size; ++x) {
      const int i = y * o.size + x;
      if (r.tri[i] < 0) continue;
      covered[i] = 1;
      observe(i, &seen);
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double wsum = 0;
      for (const TexelView& s : seen) {
        const Eigen::Vector3d& g = t.camera_gain[s.camera];
        Eigen::Vector3d c = s.colour;
        if (g != Eigen::Vector3d::Ones()) {
          for (int k = 0; k < 3; ++k) c[k] = 255 * LinearToSrgb(SrgbToLinear(c[k] / 255) / g[k]);
        }
        sum += s.weight * c;
        wsum += s.weight;
      }
      if (wsum <= 0) continue;
      for (int k = 0; k < 3; ++k) colour[static_cast<size_t>(i) * 3 + k] = static_cast<float>(sum[k] / wsum);
      t.valid[i] = 1;
      t.views[i] = static_cast<uint8_t>(std::min(static_cast<int>(seen.size()), 255));
    }
  }, o.threads);
  int seen = 0, cov = 0;
  for (int i = 0; i < texels; ++i) {
    seen += t.valid[i];
    cov += covered[i];
  }
  if (seen == 0) return MakeError(ErrorCode::kFailedPrecondition, "texture: no camera sees the mesh (wrong calibration or frame?)");
  t.coverage = double(seen) / std::max(cov, 1);
  FillFromNeighbours(o.size, &colour, &t.valid, covered, o.fill_texels, 3);
  for (size_t k = 0; k < colour.size(); ++k) {
    t.rgb[k] = static_cast<uint8_t>(std::clamp(std::lround(colour[k]), 0L, 255L));
  }
  return t;
}

Status WriteTexture(const std::filesystem::path& stem, const TextureMap& t) {
  FR_ASSIGN_OR_RETURN(auto png, EncodePngRgb8(t.rgb, t.size, t.size));
  std::vector<uint16_t> v(t.views.begin(), t.views.end());
  FR_ASSIGN_OR_RETURN(auto vpng, EncodePngGray16(v, t.size, t.size));
  FR_RETURN_IF_ERROR(AtomicWriteFile(std::filesystem::path(stem.string() + ".png"), png));
  return AtomicWriteFile(std::filesystem::path(stem.string() + "_views.png"), vpng);
}

}  // namespace facerig::recon
