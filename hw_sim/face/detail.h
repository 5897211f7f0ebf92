// The ground-truth detail layer: a displacement field in UV space, in millimetres along the surface
// normal (positive outward), evaluated exactly at any (u, v).
//
//   static (per subject):   pores  -0.06 .. 0 mm (pits, radius 0.08-0.2 mm, ~0.8 mm apart)
//                           fine lines  +-0.015 mm (oriented ridges, ~1.5 mm wavelength)
//   dynamic (expression):   forehead lines   up to -0.35 mm  x brow raise (browInnerUp, browOuterUp)
//                           crow's feet      up to -0.25 mm  x smile / eye squint / cheek squint
//                           nasolabial folds up to -0.50 mm  x smile / grin (mouthSmile, mouthUpperUp)
//                           chin dimpling    up to -0.15 mm  x chin raiser (mouthShrugLower)
// So static detail lies in [kStaticMinMm, kStaticMaxMm] and the total in [kTotalMinMm, kTotalMaxMm].
// Regions are placed from the subject's landmark UVs; sizes are set in mm through the subject's UV
// scale (mm of surface per UV unit, measured on its face triangles).
#pragma once

#include <Eigen/Core>

#include <map>
#include <string>

#include "common/ict/ict_model.h"
#include "hw_sim/face/subject.h"

namespace facerig::sim {

constexpr double kStaticMinMm = -0.08;
constexpr double kStaticMaxMm = 0.02;
constexpr double kTotalMinMm = -1.4;
constexpr double kTotalMaxMm = 0.02;

// The few blendshape activations the dynamic detail depends on, looked up once per expression.
struct DetailWeights {
  double brow = 0, squint_l = 0, squint_r = 0, smile_l = 0, smile_r = 0, chin = 0;
  static DetailWeights From(const std::map<std::string, double>& weights);
  bool any() const { return brow > 0 || squint_l > 0 || squint_r > 0 || smile_l > 0 || smile_r > 0 || chin > 0; }
};

class DetailField {
 public:
  // `base_mm` is the subject's neutral base mesh (#V by 3, mm): it sets the UV scale.
  DetailField(const IctModel& model, const Subject& subject, const Eigen::MatrixXd& base_mm);

  double StaticMm(double u, double v) const;
  // `weights`: effective blendshape weights of the expression (EffectiveWeights).
  double DynamicMm(double u, double v, const std::map<std::string, double>& weights) const;
  double DynamicMm(double u, double v, const DetailWeights& weights) const;
  double TotalMm(double u, double v, const std::map<std::string, double>& weights) const {
    return StaticMm(u, v) + DynamicMm(u, v, weights);
  }
  // The total as a sample covering `footprint_mm` of surface sees it: features under about two
  // footprints (pores, then the fine lines' shorter wavelengths) fade out rather than alias.
  double FilteredMm(double u, double v, const DetailWeights& weights, double footprint_mm) const;
  // (dd/du, dd/dv) of FilteredMm, mm per UV unit, by a central difference one footprint wide.
  Eigen::Vector2d GradientUv(double u, double v, const DetailWeights& weights, double footprint_mm) const;
  double mm_per_uv() const { return mm_per_uv_; }

 private:
  double Pores(double u, double v) const;
  double FineLines(double u, double v, double footprint_mm = 0) const;
  uint64_t seed_;
  double mm_per_uv_ = 250;
  Eigen::Vector2d up_{0, 1}, right_{1, 0};  // UV directions of the face's up and the subject's left->right
  Eigen::Vector2d lm_[68];                  // landmark UVs
};

}  // namespace facerig::sim
