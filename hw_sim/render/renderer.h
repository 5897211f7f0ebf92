// A deterministic, multi-threaded CPU rasterizer for the rig's views.
//
// Per view: every vertex is projected with the full camera model (lens distortion included, so
// straight edges bend only at vertex granularity: the dense mesh's triangles are under a pixel at the
// full setting). Triangles are rasterized with a z-buffer at supersample x supersample samples per
// pixel in bands of rows (one band per task, so memory stays bounded at 8K); depth and attributes are
// interpolated perspective-correctly (1/z is affine in the image of a pinhole camera, so the depth is
// exact for an undistorted camera). The output depends only on inputs and seed, never on the thread
// count.
//
// Shading of a sample at X with normal n, view direction v, under the rig's flash heads k (unit
// direction l_k towards the head, intensity E_k) and an ambient term A (the lit studio):
//   L = albedo (A + sum_k E_k max(0, n.l_k))
//       + rho_s F(v.h_k) / F0 (e + 8) / (8 pi) max(0, n.h_k)^e max(0, n.l_k) E_k    (per head)
// with h_k the half vector, F Schlick's Fresnel (F0 = 0.028, skin's index 1.38 and the eye's), e the
// Blinn-Phong exponent of a Beckmann roughness m (e = 2 / m^2 - 2). Skin: rho_s and m come from the
// skin function per point; eyeballs are wet (rho_s 0.5, m 0.1); the mouth socket has none.
// Detail shading: when the mesh carries `shading_normals` (the normals of the surface before its
// fine detail layer), the skin function also returns the detail's gradient in UV, filtered to the
// sample's footprint on the surface (z / (f s), mm), and the normal is tilted by it:
//   n' = normalize(n_s - (dd/du grad u + dd/dv grad v)),   grad u, grad v: the triangle's UV gradients
// so pores and wrinkles shade at every subdivision level, and features smaller than a sample do not
// alias. Samples are averaged in linear light, multiplied by the body's exposure and white balance,
// gamma encoded (sRGB), and given seeded Gaussian sensor noise.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

#include "common/camera/camera_model.h"

namespace facerig::sim {

enum class Material : uint8_t { kSkin = 0, kEyeball = 1, kMouth = 2 };

struct RenderMesh {
  Eigen::MatrixXd positions;      // #P by 3, mm, world
  Eigen::MatrixXd normals;        // #P by 3, unit
  Eigen::MatrixXi triangles;      // #T by 3
  Eigen::MatrixXi triangle_uvs;   // #T by 3 ids into uvs
  Eigen::MatrixXd uvs;            // #U by 2
  std::vector<Material> material; // #T
  // Optional, #P by 3 unit: normals of the surface before its fine detail (see the header); empty
  // means shade with `normals` and no detail gradient.
  Eigen::MatrixXd shading_normals;
  // Appends (V, F, UV ids, UVs) with one material; normals computed for the appended part.
  void Append(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Eigen::MatrixXi& FT, const Eigen::MatrixXd& UV,
              Material m, const Eigen::MatrixXd* normals = nullptr);
};

struct RenderOptions {
  int supersample = 2;        // samples per pixel along each axis
  int threads = 0;            // 0 = all cores
  double noise_sigma = 1.5;   // sensor noise, 8-bit units (sd)
  uint64_t seed = 1;
  double exposure = 1.0;      // linear gain (the body's sensitivity, the shot's aperture)
  Eigen::Vector3d white_balance{1.0, 1.0, 1.0};  // linear per-channel gains of the body
  bool specular = true;       // false: the diffuse part alone (tests that need to know what specular adds)
};

// What the skin is at one point of its UV layout, for a sample covering `footprint_mm` of surface.
struct SkinSample {
  Eigen::Vector3d albedo{0.5, 0.5, 0.5};  // linear RGB in [0, 1]
  double specular = 0;                    // rho_s at normal incidence
  double roughness = 0.35;                // Beckmann m
  Eigen::Vector2d detail_gradient{0, 0};  // d(detail mm)/du, d/dv, filtered to the footprint
};
using SkinFn = std::function<SkinSample(double u, double v, double footprint_mm)>;

struct Light {
  Eigen::Vector3d direction;  // unit, world, from the surface towards the head
  double intensity = 0.2;
};

// The rig's light set: near-uniform frontal softboxes plus the studio's ambient light.
struct Lighting {
  double ambient = 0.32;
  std::vector<Light> lights = DefaultLights();
  static std::vector<Light> DefaultLights();
};

struct Image8 {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;   // row-major, 3 bytes per pixel
};

struct DepthMap {
  int width = 0, height = 0;
  std::vector<double> z;      // camera z (mm) at pixel centres; +inf where nothing was hit
  double At(int x, int y) const { return z[static_cast<size_t>(y) * width + x]; }
};

using AlbedoFn = std::function<Eigen::Vector3d(double u, double v)>;

class Renderer {
 public:
  // A matte skin of the given albedo (calibration targets, tests).
  Renderer(const RenderMesh* mesh, AlbedoFn skin_albedo);
  Renderer(const RenderMesh* mesh, SkinFn skin, Lighting lighting = {})
      : mesh_(mesh), skin_(std::move(skin)), lighting_(std::move(lighting)) {}
  const Lighting& lighting() const { return lighting_; }
  Image8 Render(const RigCamera& cam, const RenderOptions& options) const;
  // One sample at each pixel centre.
  DepthMap Depth(const RigCamera& cam, int threads = 0) const;

 private:
  struct Hit {
    double z = std::numeric_limits<double>::infinity();
    int tri = -1;
    double b0 = 0, b1 = 0, b2 = 0;  // perspective-correct barycentrics
  };
  // Rasterizes at `s` samples per pixel axis; calls `band_done(y0, y1, hits)` for each band of pixel rows.
  void Raster(const RigCamera& cam, int s, int threads,
              const std::function<void(int y0, int y1, const std::vector<Hit>& hits)>& band_done) const;
  // `mm_per_depth`: a sample's footprint on a fronto-parallel surface per mm of depth, 1 / (f s).
  Eigen::Vector3d Shade(const Hit& h, const Eigen::Vector3d& cam_center, double mm_per_depth, bool specular) const;

  const RenderMesh* mesh_;
  SkinFn skin_;
  Lighting lighting_;
};

}  // namespace facerig::sim
