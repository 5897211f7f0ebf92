// Texture maps: the TU mesh's UV layout coloured from the calibrated photos.
//
// The surface is the same base B as the displacement map's (dpmap/displacement.h); each texel's
// point p and normal n are seen by camera c when
//   - p projects inside the image (the lens model maps it to the distorted photo, which is sampling
//     the undistorted photo exactly),
//   - p is not occluded: its camera depth is within depth_tolerance_mm of a z-buffer of the
//     occluder mesh (the raw scan if given, else B) rendered in that view,
//   - cos(theta) = n . (center_c - p) / |center_c - p| >= min_cos.
// Colour = sum_c w_c I'_c(pixel) / sum_c w_c with w_c = cos(theta)^angle_power (bilinear samples, in
// the photos' encoding). Texels no camera sees are invalid; those within fill_texels of valid ones
// are filled from their neighbours.
// Exposure compensation (on by default): the rig's bodies do not expose alike (sensitivity, aperture
// repeatability, white balance), which shows as seams where the views' weights cross over. Per
// camera c and channel k a gain g_ck is estimated from a grid of gain_grid^2 texels seen by >= 2
// cameras (values clipped below 8 or above 247 left out), in linear light (sRGB decoded):
//   log I_ckt = log g_ck + log a_kt,  minimised robustly by alternating a_kt = mean_c(log I - log g)
//   and log g_ck = median_t(log I - log a), gauge mean_c log g_ck = 0 (the average body),
// for gain_iterations rounds; cameras with fewer than min_gain_samples texels keep g = 1. Then
// I'_c = encode(decode(I_c) / g_c). Lambertian shading is the same in every view, so it cancels; a
// specular highlight is view dependent and is what the median is for.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
#include <vector>

#include "common/base/result.h"
#include "common/camera/camera_model.h"
#include "common/camera/photo.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {


struct TextureOptions {
  int size = 4096;                 // texels per side
  int base_levels = 2;             // butterfly subdivisions of the TU mesh (as the displacement map)
  double min_cos = 0.25;           // grazing views (> ~75 deg) do not contribute
  double angle_power = 2.0;        // weight = cos(theta)^angle_power
  double depth_tolerance_mm = 1.5; // visibility test slack
  int fill_texels = 8;
  bool exposure_compensation = true;  // per-camera gains, see above
  int gain_grid = 256;             // texels per side of the gain estimation grid (>= 8)
  int gain_iterations = 15;        // alternation rounds
  int min_gain_samples = 50;       // texels a camera must see to get its own gain
  int threads = 0;
  Status Check() const;
};

struct TextureMap {
  int size = 0;
  std::vector<uint8_t> rgb;        // size^2 * 3, row 0 = top (v = 1)
  std::vector<char> valid;         // seen by a camera (or filled)
  std::vector<uint8_t> views;      // size^2: how many cameras contributed
  double coverage = 0;             // seen / covered texels
  std::vector<Eigen::Vector3d> camera_gain;  // per photo, linear RGB gain divided out (1 = none)
  std::vector<int> gain_samples;             // per photo, grid texels it saw with another camera
};

// `occluder` (e.g. the raw scan) may be null.
Result<TextureMap> ComputeTexture(const Mesh& tu, const std::vector<Photo>& photos, const TextureOptions& options,
                                  const Mesh* occluder = nullptr);
// <stem>.png (RGB8) and <stem>_views.png (16-bit: contributing cameras), atomically.
Status WriteTexture(const std::filesystem::path& stem, const TextureMap& map);

// Camera z (mm) of the nearest surface of (V, F) at each pixel centre of `cam` (width x height), +inf
// where empty. Vertices are projected with the lens model; depth is interpolated linearly in the image.
std::vector<float> DepthBuffer(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const RigCamera& cam, int width,
                               int height);

}  // namespace facerig::recon
