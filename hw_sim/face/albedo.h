// The ground-truth skin albedo (linear RGB in [0, 1]) as a function of UV: the subject's tone,
// multi-scale variation (3 octaves of value noise, +-8 %), pores (darker with their depth), freckles,
// redder and darker lips (inside the outer lip contour, landmarks 48-59) and darker brows (bands along
// landmarks 17-21 and 22-26). Exact at any (u, v), so MVS has texture and tests have truth.
#pragma once

#include <Eigen/Core>

#include "hw_sim/face/detail.h"
#include "common/ict/ict_model.h"
#include "hw_sim/face/subject.h"

namespace facerig::sim {

class AlbedoField {
 public:
  AlbedoField(const IctModel& model, const Subject& subject, const DetailField& detail);
  Eigen::Vector3d At(double u, double v) const;

 private:
  double Noise(double u, double v, double cell_mm, uint64_t salt) const;
  const DetailField& detail_;
  Eigen::Vector3d tone_;
  double freckles_;
  uint64_t seed_;
  double mm_per_uv_;
  Eigen::Vector2d lip_[12];
  Eigen::Vector2d brow_[10];
};

}  // namespace facerig::sim
