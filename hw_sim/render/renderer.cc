#include "common/base/hash.h"
#include "hw_sim/render/renderer.h"

#include <atomic>

#include <Eigen/Geometry>
#include <cmath>
#include <thread>

#include "common/base/parallel.h"
#include "common/image/srgb.h"
#include "hw_sim/face/dense_mesh.h"

namespace facerig::sim {
namespace {

constexpr int kBandRows = 32;

uint64_t Mix(uint64_t x) { return Mix64(x); }



}  // namespace

void RenderMesh::Append(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Eigen::MatrixXi& FT,
                        const Eigen::MatrixXd& UV, Material m, const Eigen::MatrixXd* N) {
  const int p0 = static_cast<int>(positions.rows()), u0 = static_cast<int>(uvs.rows()), t0 = static_cast<int>(triangles.rows());
  Eigen::MatrixXd n = N ? *N : VertexNormals(V, F);
  positions.conservativeResize(p0 + V.rows(), 3);
  normals.conservativeResize(p0 + V.rows(), 3);
  positions.bottomRows(V.rows()) = V;
  normals.bottomRows(V.rows()) = n;
  uvs.conservativeResize(u0 + UV.rows(), 2);
  if (UV.rows()) uvs.bottomRows(UV.rows()) = UV;
  triangles.conservativeResize(t0 + F.rows(), 3);
  triangle_uvs.conservativeResize(t0 + F.rows(), 3);
  triangles.bottomRows(F.rows()) = F.array() + p0;
  triangle_uvs.bottomRows(F.rows()) = FT.array() + u0;
  material.insert(material.end(), F.rows(), m);
}

void Renderer::Raster(const RigCamera& cam, int s, int threads,
                      const std::function<void(int, int, const std::vector<Hit>&)>& band_done) const {
  const RenderMesh& m = *mesh_;
  const int np = static_cast<int>(m.positions.rows()), nt = static_cast<int>(m.triangles.rows());
  // Project every vertex once (sample-space coordinates).
  std::vector<Eigen::Vector2d> px(np);
  std::vector<double> z(np);
  ParallelFor(np, [&](int i) {
    Eigen::Vector2d p;
    double d;
    bool ok = cam.Project(m.positions.row(i).transpose(), &p, &d);
    px[i] = ok ? Eigen::Vector2d(p * s) : Eigen::Vector2d(NAN, NAN);
    z[i] = ok ? d : -1;
  }, threads);
  const int W = cam.width * s, H = cam.height * s;
  const int bands = (cam.height + kBandRows - 1) / kBandRows;
  std::vector<std::vector<int>> bins(bands);
  for (int t = 0; t < nt; ++t) {
    int a = m.triangles(t, 0), b = m.triangles(t, 1), c = m.triangles(t, 2);
    if (z[a] <= 0 || z[b] <= 0 || z[c] <= 0) continue;
    double ymin = std::min({px[a].y(), px[b].y(), px[c].y()}), ymax = std::max({px[a].y(), px[b].y(), px[c].y()});
    double xmin = std::min({px[a].x(), px[b].x(), px[c].x()}), xmax = std::max({px[a].x(), px[b].x(), px[c].x()});
    if (ymax < 0 || ymin >= H || xmax < 0 || xmin >= W) continue;
    int b0 = std::max(0, static_cast<int>(std::floor(ymin / s)) / kBandRows);
    int b1 = std::min(bands - 1, static_cast<int>(std::floor(ymax / s)) / kBandRows);
    for (int k = b0; k <= b1; ++k) bins[k].push_back(t);
  }
  ParallelFor(bands, [&](int band) {
    const int y0 = band * kBandRows, y1 = std::min(cam.height, y0 + kBandRows);
    const int sy0 = y0 * s, sy1 = y1 * s;
    std::vector<Hit> hits(static_cast<size_t>(W) * (sy1 - sy0));
    for (int t : bins[band]) {
      int ia = m.triangles(t, 0), ib = m.triangles(t, 1), ic = m.triangles(t, 2);
      const Eigen::Vector2d &A = px[ia], &B = px[ib], &C = px[ic];
      double area = (B.x() - A.x()) * (C.y() - A.y()) - (B.y() - A.y()) * (C.x() - A.x());
      if (std::abs(area) < 1e-18) continue;
      int xa = std::max(0, static_cast<int>(std::floor(std::min({A.x(), B.x(), C.x()}) - 0.5)));
      int xb = std::min(W - 1, static_cast<int>(std::ceil(std::max({A.x(), B.x(), C.x()}) - 0.5)));
      int ya = std::max(sy0, static_cast<int>(std::floor(std::min({A.y(), B.y(), C.y()}) - 0.5)));
      int yb = std::min(sy1 - 1, static_cast<int>(std::ceil(std::max({A.y(), B.y(), C.y()}) - 0.5)));
      const double iza = 1 / z[ia], izb = 1 / z[ib], izc = 1 / z[ic];
      for (int y = ya; y <= yb; ++y) {
        const double sy = y + 0.5;
        for (int x = xa; x <= xb; ++x) {
          const double sx = x + 0.5;
          double w0 = ((B.x() - sx) * (C.y() - sy) - (B.y() - sy) * (C.x() - sx)) / area;
          double w1 = ((C.x() - sx) * (A.y() - sy) - (C.y() - sy) * (A.x() - sx)) / area;
          double w2 = 1 - w0 - w1;
          if (w0 < 0 || w1 < 0 || w2 < 0) continue;
          double iz = w0 * iza + w1 * izb + w2 * izc;
          double depth = 1 / iz;
          Hit& h = hits[static_cast<size_t>(y - sy0) * W + x];
          if (depth < h.z || (depth == h.z && t < h.tri)) {
            h.z = depth;
            h.tri = t;
            h.b0 = w0 * iza * depth;
            h.b1 = w1 * izb * depth;
            h.b2 = w2 * izc * depth;
          }
        }
      }
    }
    band_done(y0, y1, hits);
  }, threads);
}

std::vector<Light> Lighting::DefaultLights() {
  return {{Eigen::Vector3d(-0.5, 0.4, 1).normalized(), 0.2}, {Eigen::Vector3d(0.5, 0.4, 1).normalized(), 0.2},
          {Eigen::Vector3d(0, -0.3, 1).normalized(), 0.2}, {Eigen::Vector3d(0, 0.8, 0.6).normalized(), 0.2}};
}

Renderer::Renderer(const RenderMesh* mesh, AlbedoFn skin_albedo) : mesh_(mesh) {
  skin_ = [a = std::move(skin_albedo)](double u, double v, double) {
    SkinSample s;
    s.albedo = a(u, v);
    return s;
  };
}

namespace {
constexpr double kF0 = 0.028;  // Fresnel reflectance at normal incidence, n = 1.38

// The specular lobe of one head (see the header), without rho_s.
double SpecularLobe(const Eigen::Vector3d& n, const Eigen::Vector3d& l, const Eigen::Vector3d& view, double m) {
  const double nl = n.dot(l);
  if (nl <= 0) return 0;
  const Eigen::Vector3d hv = (l + view).normalized();
  const double nh = n.dot(hv);
  if (nh <= 0) return 0;
  const double e = std::max(1.0, 2 / (m * m) - 2);
  const double vh = std::clamp(view.dot(hv), 0.0, 1.0);
  const double fresnel = (kF0 + (1 - kF0) * std::pow(1 - vh, 5)) / kF0;
  return fresnel * (e + 8) / (8 * 3.141592653589793) * std::pow(nh, e) * nl;
}

// The surface gradients of u and v over triangle (A, B, C) with UVs (a, b, c): the vectors in the
// triangle's plane with grad u . (B - A) = b.u - a.u, and so on.
void UvGradients(const Eigen::Vector3d& A, const Eigen::Vector3d& B, const Eigen::Vector3d& C, const Eigen::Vector2d& a,
                 const Eigen::Vector2d& b, const Eigen::Vector2d& c, Eigen::Vector3d* gu, Eigen::Vector3d* gv) {
  const Eigen::Vector3d e1 = B - A, e2 = C - A;
  const double g11 = e1.dot(e1), g12 = e1.dot(e2), g22 = e2.dot(e2), det = g11 * g22 - g12 * g12;
  if (std::abs(det) < 1e-18) {
    gu->setZero();
    gv->setZero();
    return;
  }
  const Eigen::Vector2d du(b.x() - a.x(), c.x() - a.x()), dv(b.y() - a.y(), c.y() - a.y());
  // grad = [e1 e2] G^-1 d
  auto solve = [&](const Eigen::Vector2d& d) {
    const double x = (g22 * d.x() - g12 * d.y()) / det, y = (-g12 * d.x() + g11 * d.y()) / det;
    return Eigen::Vector3d(x * e1 + y * e2);
  };
  *gu = solve(du);
  *gv = solve(dv);
}
}  // namespace

Eigen::Vector3d Renderer::Shade(const Hit& h, const Eigen::Vector3d& cam_center, double mm_per_depth,
                                bool specular) const {
  const RenderMesh& m = *mesh_;
  const int a = m.triangles(h.tri, 0), b = m.triangles(h.tri, 1), c = m.triangles(h.tri, 2);
  Eigen::Vector3d X = h.b0 * m.positions.row(a) + h.b1 * m.positions.row(b) + h.b2 * m.positions.row(c);
  const bool detailed = m.shading_normals.rows() == m.positions.rows();
  const Eigen::MatrixXd& N = detailed ? m.shading_normals : m.normals;
  Eigen::Vector3d n = (h.b0 * N.row(a) + h.b1 * N.row(b) + h.b2 * N.row(c)).normalized();
  Eigen::Vector3d view = (cam_center - X).normalized();
  Eigen::Vector3d albedo = Eigen::Vector3d::Zero();
  double rho_s = 0, rough = 0.35;
  switch (m.material[h.tri]) {
    case Material::kSkin: {
      const Eigen::Vector2d ua = m.uvs.row(m.triangle_uvs(h.tri, 0)), ub = m.uvs.row(m.triangle_uvs(h.tri, 1)),
                            uc = m.uvs.row(m.triangle_uvs(h.tri, 2));
      const Eigen::Vector2d uv = h.b0 * ua + h.b1 * ub + h.b2 * uc;
      const SkinSample s = skin_(uv.x(), uv.y(), h.z * mm_per_depth);
      albedo = s.albedo;
      rho_s = s.specular;
      rough = s.roughness;
      if (detailed && (s.detail_gradient.x() != 0 || s.detail_gradient.y() != 0)) {
        Eigen::Vector3d gu, gv;
        UvGradients(m.positions.row(a), m.positions.row(b), m.positions.row(c), ua, ub, uc, &gu, &gv);
        n = (n - s.detail_gradient.x() * gu - s.detail_gradient.y() * gv).normalized();
      }
      break;
    }
    case Material::kEyeball: {
      double f = n.z();  // the eyes look along +z
      albedo = f > 0.995 ? Eigen::Vector3d(0.02, 0.02, 0.02) : f > 0.975 ? Eigen::Vector3d(0.25, 0.15, 0.08)
                                                                          : Eigen::Vector3d(0.8, 0.78, 0.75);
      rho_s = 0.5;
      rough = 0.1;
      break;
    }
    case Material::kMouth: albedo = Eigen::Vector3d(0.12, 0.04, 0.04); break;
  }
  if (n.dot(view) < 0) n = -n;
  double diffuse = lighting_.ambient, spec = 0;
  for (const Light& l : lighting_.lights) {
    diffuse += l.intensity * std::max(0.0, n.dot(l.direction));
    if (specular && rho_s > 0) spec += l.intensity * SpecularLobe(n, l.direction, view, rough);
  }
  return albedo * diffuse + Eigen::Vector3d::Constant(rho_s * spec);
}

Image8 Renderer::Render(const RigCamera& cam, const RenderOptions& o) const {
  Image8 img;
  img.width = cam.width;
  img.height = cam.height;
  img.rgb.assign(static_cast<size_t>(cam.width) * cam.height * 3, 0);
  const int s = std::max(1, o.supersample);
  const Eigen::Vector3d center = cam.Center();
  const Eigen::Vector3d background(0.02, 0.02, 0.022);
  const double mm_per_depth = 1.0 / (cam.fx * s);
  const Eigen::Vector3d gain = o.exposure * o.white_balance;
  Raster(cam, s, o.threads, [&](int y0, int y1, const std::vector<Hit>& hits) {
    const int W = cam.width * s;
    for (int y = y0; y < y1; ++y) {
      for (int x = 0; x < cam.width; ++x) {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (int j = 0; j < s; ++j) {
          for (int i = 0; i < s; ++i) {
            const Hit& h = hits[static_cast<size_t>((y - y0) * s + j) * W + x * s + i];
            sum += h.tri >= 0 ? Shade(h, center, mm_per_depth, o.specular) : background;
          }
        }
        sum = sum.cwiseProduct(gain) / (s * s);
        uint8_t* p = &img.rgb[(static_cast<size_t>(y) * cam.width + x) * 3];
        for (int c = 0; c < 3; ++c) {
          uint64_t hsh = Mix(o.seed ^ Mix(static_cast<uint64_t>(cam.index) * 1000003 + c) ^
                             (static_cast<uint64_t>(y) << 32 | static_cast<uint32_t>(x)));
          double v = 255 * LinearToSrgb(sum[c]) + o.noise_sigma * HashToGauss(hsh);
          p[c] = static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L));
        }
      }
    }
  });
  return img;
}

DepthMap Renderer::Depth(const RigCamera& cam, int threads) const {
  DepthMap d;
  d.width = cam.width;
  d.height = cam.height;
  d.z.assign(static_cast<size_t>(cam.width) * cam.height, std::numeric_limits<double>::infinity());
  Raster(cam, 1, threads, [&](int y0, int y1, const std::vector<Hit>& hits) {
    for (int y = y0; y < y1; ++y) {
      for (int x = 0; x < cam.width; ++x) d.z[static_cast<size_t>(y) * cam.width + x] = hits[static_cast<size_t>(y - y0) * cam.width + x].z;
    }
  });
  return d;
}

}  // namespace facerig::sim
