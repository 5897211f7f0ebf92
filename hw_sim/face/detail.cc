#include "common/base/hash.h"
#include "hw_sim/face/detail.h"

#include <cmath>

#include <Eigen/Geometry>

namespace facerig::sim {
namespace {

uint64_t Mix(uint64_t x) { return Mix64(x); }
double U01(uint64_t h) { return HashToUnit(h); }
double Smooth(double x) {  // 1 at 0, 0 at >= 1
  x = std::clamp(x, 0.0, 1.0);
  return 1 - x * x * (3 - 2 * x);
}
double W(const std::map<std::string, double>& w, const char* name) {
  auto it = w.find(name);
  return it == w.end() ? 0.0 : it->second;
}
// Distance from p to segment ab.
double SegDist(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b, double* t_out) {
  Eigen::Vector2d ab = b - a;
  double t = std::clamp((p - a).dot(ab) / std::max(1e-12, ab.squaredNorm()), 0.0, 1.0);
  if (t_out) *t_out = t;
  return (p - (a + t * ab)).norm();
}

}  // namespace

DetailField::DetailField(const IctModel& m, const Subject& s, const Eigen::MatrixXd& base_mm) : seed_(Mix(s.seed + 77)) {
  // UV scale from face triangles: sqrt(sum 3D area / sum UV area).
  double a3 = 0, a2 = 0;
  for (int f = 0; f < m.triangles.rows(); ++f) {
    if (m.triangles(f, 0) > IctRegions::kFaceEnd || m.triangles(f, 1) > IctRegions::kFaceEnd ||
        m.triangles(f, 2) > IctRegions::kFaceEnd) {
      continue;
    }
    Eigen::Vector3d p0 = base_mm.row(m.triangles(f, 0)), p1 = base_mm.row(m.triangles(f, 1)),
                    p2 = base_mm.row(m.triangles(f, 2));
    Eigen::Vector2d t0 = m.uvs.row(m.triangle_uvs(f, 0)), t1 = m.uvs.row(m.triangle_uvs(f, 1)),
                    t2 = m.uvs.row(m.triangle_uvs(f, 2));
    a3 += 0.5 * (p1 - p0).cross(p2 - p0).norm();
    Eigen::Vector2d e1 = t1 - t0, e2 = t2 - t0;
    a2 += 0.5 * std::abs(e1.x() * e2.y() - e1.y() * e2.x());
  }
  if (a2 > 0) mm_per_uv_ = std::sqrt(a3 / a2);
  Eigen::MatrixXd vuv = m.VertexUvs();
  for (int i = 0; i < 68; ++i) lm_[i] = vuv.row(m.landmarks[i]);
  up_ = (lm_[27] - lm_[8]).normalized();            // chin -> nose bridge
  right_ = Eigen::Vector2d(up_.y(), -up_.x());
  if ((lm_[45] - lm_[36]).dot(right_) < 0) right_ = -right_;  // from landmark 36 towards 45
}

double DetailField::Pores(double u, double v) const {
  const double spacing = 0.8 / mm_per_uv_;  // ~0.8 mm between pores
  int cx = static_cast<int>(std::floor(u / spacing)), cy = static_cast<int>(std::floor(v / spacing));
  double d = 0;
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      uint64_t h = Mix(seed_ ^ (static_cast<uint64_t>(cx + dx) * 73856093ull) ^ (static_cast<uint64_t>(cy + dy) * 19349663ull));
      double px = (cx + dx + U01(h)) * spacing, py = (cy + dy + U01(Mix(h))) * spacing;
      double r = (0.08 + 0.12 * U01(Mix(h + 1))) / mm_per_uv_;
      double depth = 0.02 + 0.04 * U01(Mix(h + 2));
      double q = ((u - px) * (u - px) + (v - py) * (v - py)) / (r * r);
      if (q < 9) d = std::min(d, -depth * std::exp(-q));
    }
  }
  return d;
}

namespace {
// 1 for features of size `size_mm` seen by a sample of `footprint_mm`, fading to 0 from a quarter
// to a half of the feature per sample (the sampling limit of the feature).
double Resolved(double size_mm, double footprint_mm) { return Smooth((footprint_mm / size_mm - 0.25) / 0.25); }

}  // namespace

double DetailField::FineLines(double u, double v, double footprint_mm) const {
  double d = 0;
  for (int k = 0; k < 3; ++k) {
    const double lambda_mm = 1.2 + 0.6 * k;
    const double keep = footprint_mm > 0 ? Resolved(lambda_mm, footprint_mm) : 1.0;
    if (keep <= 0) continue;
    double ang = 3.14159265 * U01(Mix(seed_ + 10 + k));
    double lambda = lambda_mm / mm_per_uv_;
    double phase = 6.2831853 * U01(Mix(seed_ + 20 + k));
    d += keep * 0.005 * std::sin(6.2831853 * (u * std::cos(ang) + v * std::sin(ang)) / lambda + phase);
  }
  return d;  // |d| <= 0.015 mm
}

double DetailField::StaticMm(double u, double v) const { return Pores(u, v) + FineLines(u, v); }

DetailWeights DetailWeights::From(const std::map<std::string, double>& w) {
  DetailWeights d;
  if (w.empty()) return d;
  d.brow = 0.25 * (W(w, "browInnerUp_L") + W(w, "browInnerUp_R") + W(w, "browOuterUp_L") + W(w, "browOuterUp_R"));
  d.squint_l = std::max({W(w, "mouthSmile_L"), W(w, "eyeSquint_L"), W(w, "cheekSquint_L")});
  d.squint_r = std::max({W(w, "mouthSmile_R"), W(w, "eyeSquint_R"), W(w, "cheekSquint_R")});
  d.smile_l = std::max(W(w, "mouthSmile_L"), W(w, "mouthUpperUp_L"));
  d.smile_r = std::max(W(w, "mouthSmile_R"), W(w, "mouthUpperUp_R"));
  d.chin = W(w, "mouthShrugLower");
  return d;
}

double DetailField::FilteredMm(double u, double v, const DetailWeights& w, double footprint_mm) const {
  // Pores are 0.16-0.4 mm across.
  const double pores = Resolved(0.3, footprint_mm);
  return (pores > 0 ? pores * Pores(u, v) : 0.0) + FineLines(u, v, footprint_mm) + DynamicMm(u, v, w);
}

Eigen::Vector2d DetailField::GradientUv(double u, double v, const DetailWeights& w, double footprint_mm) const {
  const double h = std::max(footprint_mm, 0.02) / mm_per_uv_;
  return Eigen::Vector2d(FilteredMm(u + h / 2, v, w, footprint_mm) - FilteredMm(u - h / 2, v, w, footprint_mm),
                         FilteredMm(u, v + h / 2, w, footprint_mm) - FilteredMm(u, v - h / 2, w, footprint_mm)) / h;
}

double DetailField::DynamicMm(double u, double v, const std::map<std::string, double>& w) const {
  if (w.empty()) return 0;
  return DynamicMm(u, v, DetailWeights::From(w));
}

double DetailField::DynamicMm(double u, double v, const DetailWeights& w) const {
  if (!w.any()) return 0;
  const Eigen::Vector2d p(u, v);
  const double mm = mm_per_uv_;
  double d = 0;
  // Forehead lines: above the brows, horizontal, 8 mm apart.
  const double brow = w.brow;
  if (brow > 0) {
    Eigen::Vector2d c = 0.5 * (lm_[19] + lm_[24]) + up_ * (22.0 / mm);
    Eigen::Vector2d q = p - c;
    double x = q.dot(right_) * mm, y = q.dot(up_) * mm;  // mm, centred on the forehead
    double win = Smooth(std::abs(x) / 45.0) * Smooth(std::abs(y) / 16.0);
    if (win > 0) d -= 0.35 * brow * win * std::pow(0.5 + 0.5 * std::cos(6.2831853 * y / 8.0), 3);
  }
  // Crow's feet: radial lines fanning out of the outer eye corners.
  const double squint_l = w.squint_l, squint_r = w.squint_r;
  for (int side = 0; side < 2; ++side) {
    double a = side == 0 ? squint_r : squint_l;  // landmark 36 is the subject's right eye corner
    if (a <= 0) continue;
    Eigen::Vector2d corner = side == 0 ? lm_[36] : lm_[45];
    Eigen::Vector2d out = side == 0 ? -right_ : right_;
    Eigen::Vector2d q = p - corner;
    double x = q.dot(out) * mm, y = q.dot(up_) * mm;
    if (x < 2) continue;
    double r = std::hypot(x, y), th = std::atan2(y, x);
    double win = Smooth(r / 16.0) * Smooth(std::abs(th) / 1.0) * std::clamp((x - 2) / 3.0, 0.0, 1.0);
    if (win > 0) d -= 0.25 * a * win * std::pow(0.5 + 0.5 * std::cos(th * 9.0), 4);
  }
  // Nasolabial folds: grooves from the nose wings to beyond the mouth corners.
  const double smile_l = w.smile_l, smile_r = w.smile_r;
  for (int side = 0; side < 2; ++side) {
    double a = side == 0 ? smile_r : smile_l;
    if (a <= 0) continue;
    Eigen::Vector2d wing = side == 0 ? lm_[31] : lm_[35];
    Eigen::Vector2d mouth = side == 0 ? lm_[48] : lm_[54];
    Eigen::Vector2d out = side == 0 ? -right_ : right_;
    Eigen::Vector2d a0 = wing + out * (3.0 / mm), a1 = mouth + out * (6.0 / mm) - up_ * (6.0 / mm);
    double t;
    double dist = SegDist(p, a0, a1, &t) * mm;
    d -= 0.5 * a * std::exp(-(dist * dist) / (1.6 * 1.6)) * std::sin(3.14159265 * std::clamp(t, 0.0, 1.0));
  }
  // Chin dimpling: a cellular bump field on the chin.
  const double chin = w.chin;
  if (chin > 0) {
    Eigen::Vector2d c = 0.5 * (lm_[8] + lm_[57]);
    Eigen::Vector2d q = p - c;
    double x = q.dot(right_) * mm, y = q.dot(up_) * mm;
    double win = Smooth(std::hypot(x / 18.0, y / 10.0));
    if (win > 0) {
      double cell = 3.0;
      int ix = static_cast<int>(std::floor(x / cell)), iy = static_cast<int>(std::floor(y / cell));
      double best = 1e9;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          uint64_t h = Mix(seed_ ^ 0xC41Aull ^ (static_cast<uint64_t>(ix + dx) * 73856093ull) ^
                           (static_cast<uint64_t>(iy + dy) * 19349663ull));
          double cx = (ix + dx + U01(h)) * cell, cy = (iy + dy + U01(Mix(h))) * cell;
          best = std::min(best, std::hypot(x - cx, y - cy));
        }
      }
      d -= 0.15 * chin * win * std::exp(-(best * best) / (1.0 * 1.0));
    }
  }
  return d;
}

}  // namespace facerig::sim
