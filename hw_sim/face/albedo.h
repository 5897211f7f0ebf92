// The ground-truth skin albedo (linear RGB in [0, 1]) as a function of UV: the subject's tone,
// multi-scale variation (3 octaves of value noise, +-8 %), pores (darker with their depth), vellus
// hair follicles (200-380 per cm^2 per subject, around the 292 +- 75 per cm^2 Otberg et al. 2004
// counted on the forehead, J Invest Dermatol 122:14), freckles,
// redder and darker lips (inside the outer lip contour, landmarks 48-59) and darker brows (bands along
// landmarks 17-21 and 22-26). Exact at any (u, v), so MVS has texture and tests have truth.
//
// Specular (the rho_s and Beckmann roughness m of the renderer's skin lobe): a per-subject oiliness
// in [0.7, 1.3] times a base rho_s of 0.12, raised towards 0.3 in the T-zone (forehead, nose, chin),
// where skin is oiliest, smoother on the lips (m 0.25) and low in the brows' hair. The magnitudes are
// of the order of the per-region Torrance-Sparrow fits of Weyrich et al. 2006 ("Analysis of human
// faces using a measurement-based skin reflectance model", SIGGRAPH): brighter, sharper highlights
// on forehead and nose than on the cheeks; the exact values here are assumptions, not their table.
#pragma once

#include <Eigen/Core>

#include "hw_sim/face/detail.h"
#include "common/ict/ict_model.h"
#include "hw_sim/face/subject.h"

namespace facerig::sim {

class AlbedoField {
 public:
  AlbedoField(const IctModel& model, const Subject& subject, const DetailField& detail);
  Eigen::Vector3d At(double u, double v) const { return At(u, v, 0); }
  // As a sample covering `footprint_mm` of skin sees it: pores' darkening fades out once they are
  // under two samples across (DetailField::FilteredMm).
  Eigen::Vector3d At(double u, double v, double footprint_mm) const;
  // Albedo, rho_s and Beckmann m at one point, the lip and brow tests made once (the renderer's skin).
  struct Reflectance {
    Eigen::Vector3d albedo;
    double specular;
    double roughness;
  };
  Reflectance Sample(double u, double v, double footprint_mm) const;

 private:
  bool InLips(const Eigen::Vector2d& p) const;
  double BrowMm(const Eigen::Vector2d& p) const;  // distance to the brows' lines, mm
  double Rho(const Eigen::Vector2d& p, bool lips, double brow_mm) const;
  Eigen::Vector3d Albedo(double u, double v, double footprint_mm, bool lips, double brow_mm) const;
  double Noise(double u, double v, double cell_mm, uint64_t salt) const;
  const DetailField& detail_;
  Eigen::Vector3d tone_;
  double freckles_;
  uint64_t seed_;
  double mm_per_uv_;
  Eigen::Vector2d lip_[12];
  Eigen::Vector2d brow_[10];
  Eigen::Vector2d forehead_, nose_, chin_;  // T-zone centres, UV
  double oil_ = 1.0;
  double follicle_density_ = 2.9;  // per mm^2
};

}  // namespace facerig::sim
