// A deterministic, multi-threaded CPU rasterizer for the rig's views.
//
// Per view: every vertex is projected with the full camera model (lens distortion included, so
// straight edges bend only at vertex granularity: the dense mesh's triangles are under a pixel at the
// full setting). Triangles are rasterized with a z-buffer at supersample x supersample samples per
// pixel in bands of rows (one band per task, so memory stays bounded at 8K); depth and attributes are
// interpolated perspective-correctly (1/z is affine in the image of a pinhole camera, so the depth is
// exact for an undistorted camera); samples are shaded (albedo from UV, Lambertian under the rig's
// near-uniform light set plus a weak Blinn-Phong specular term), averaged in linear light, gamma
// encoded, and given seeded Gaussian sensor noise. The output depends only on inputs and seed, never
// on the thread count.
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
  // Appends (V, F, UV ids, UVs) with one material; normals computed for the appended part.
  void Append(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Eigen::MatrixXi& FT, const Eigen::MatrixXd& UV,
              Material m, const Eigen::MatrixXd* normals = nullptr);
};

struct RenderOptions {
  int supersample = 2;        // samples per pixel along each axis
  int threads = 0;            // 0 = all cores
  double noise_sigma = 1.5;   // sensor noise, 8-bit units (sd)
  uint64_t seed = 1;
  double exposure = 1.0;      // linear gain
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
  Renderer(const RenderMesh* mesh, AlbedoFn skin_albedo) : mesh_(mesh), albedo_(std::move(skin_albedo)) {}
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
  Eigen::Vector3d Shade(const Hit& h, const Eigen::Vector3d& cam_center) const;

  const RenderMesh* mesh_;
  AlbedoFn albedo_;
};

}  // namespace facerig::sim
