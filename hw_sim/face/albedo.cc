#include "common/base/hash.h"
#include "hw_sim/face/albedo.h"

#include <cmath>

#include <Eigen/Geometry>

namespace facerig::sim {
namespace {
uint64_t Mix(uint64_t x) { return Mix64(x); }
double U01(uint64_t h) { return HashToUnit(h); }
double Hash2(int x, int y, uint64_t s) {
  return U01(Mix(s ^ (static_cast<uint64_t>(x) * 73856093ull) ^ (static_cast<uint64_t>(y) * 19349663ull)));
}
bool InPolygon(const Eigen::Vector2d& p, const Eigen::Vector2d* poly, int n) {
  bool in = false;
  for (int i = 0, j = n - 1; i < n; j = i++) {
    if (((poly[i].y() > p.y()) != (poly[j].y() > p.y())) &&
        (p.x() < (poly[j].x() - poly[i].x()) * (p.y() - poly[i].y()) / (poly[j].y() - poly[i].y()) + poly[i].x())) {
      in = !in;
    }
  }
  return in;
}
double SegDist(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  Eigen::Vector2d ab = b - a;
  double t = std::clamp((p - a).dot(ab) / std::max(1e-12, ab.squaredNorm()), 0.0, 1.0);
  return (p - (a + t * ab)).norm();
}
}  // namespace

AlbedoField::AlbedoField(const IctModel& m, const Subject& s, const DetailField& detail)
    : detail_(detail), tone_(s.skin_rgb), freckles_(s.freckle_density), seed_(Mix(s.seed + 991)),
      mm_per_uv_(detail.mm_per_uv()) {
  Eigen::MatrixXd vuv = m.VertexUvs();
  for (int i = 0; i < 12; ++i) lip_[i] = vuv.row(m.landmarks[48 + i]);
  for (int i = 0; i < 10; ++i) brow_[i] = vuv.row(m.landmarks[17 + i]);
  const Eigen::Vector2d mid_brow = 0.5 * (brow_[2] + brow_[7]);
  nose_ = vuv.row(m.landmarks[30]);
  chin_ = vuv.row(m.landmarks[8]);
  forehead_ = mid_brow + 0.6 * (mid_brow - nose_);
  oil_ = 0.7 + 0.6 * U01(Mix(seed_ + 31));
  follicle_density_ = 2.0 + 1.8 * U01(Mix(seed_ + 32));
}

double AlbedoField::Noise(double u, double v, double cell_mm, uint64_t salt) const {
  double x = u * mm_per_uv_ / cell_mm, y = v * mm_per_uv_ / cell_mm;
  int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
  double fx = x - ix, fy = y - iy;
  fx = fx * fx * (3 - 2 * fx);
  fy = fy * fy * (3 - 2 * fy);
  double a = Hash2(ix, iy, salt), b = Hash2(ix + 1, iy, salt), c = Hash2(ix, iy + 1, salt), d = Hash2(ix + 1, iy + 1, salt);
  return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy - 0.5;  // [-0.5, 0.5]
}

bool AlbedoField::InLips(const Eigen::Vector2d& p) const { return InPolygon(p, lip_, 12); }

double AlbedoField::BrowMm(const Eigen::Vector2d& p) const {
  return std::min(SegDist(p, brow_[0], brow_[2]), std::min(SegDist(p, brow_[2], brow_[4]),
                  std::min(SegDist(p, brow_[5], brow_[7]), SegDist(p, brow_[7], brow_[9])))) * mm_per_uv_;
}

double AlbedoField::Rho(const Eigen::Vector2d& p, bool lips, double brow_mm) const {
  auto bump = [&](const Eigen::Vector2d& c, double radius_mm) {
    return std::exp(-(p - c).squaredNorm() * mm_per_uv_ * mm_per_uv_ / (radius_mm * radius_mm));
  };
  const double tzone = std::max({bump(forehead_, 30), bump(nose_, 14), bump(chin_, 12)});
  double rho = 0.12 + 0.18 * tzone;
  if (lips) rho = 0.2;
  if (brow_mm < 4) rho *= 0.3 + 0.7 * brow_mm / 4;
  return oil_ * rho;
}

Eigen::Vector3d AlbedoField::At(double u, double v, double footprint_mm) const {
  const Eigen::Vector2d p(u, v);
  return Albedo(u, v, footprint_mm, InLips(p), BrowMm(p));
}

AlbedoField::Reflectance AlbedoField::Sample(double u, double v, double footprint_mm) const {
  const Eigen::Vector2d p(u, v);
  const bool lips = InLips(p);
  const double brow_mm = BrowMm(p);
  return {Albedo(u, v, footprint_mm, lips, brow_mm), Rho(p, lips, brow_mm), lips ? 0.25 : 0.35};
}

Eigen::Vector3d AlbedoField::Albedo(double u, double v, double footprint_mm, bool lips, double bd) const {
  Eigen::Vector3d c = tone_;
  double var = 0.08 * Noise(u, v, 20, seed_) + 0.05 * Noise(u, v, 5, seed_ + 1) + 0.04 * Noise(u, v, 1.2, seed_ + 2);
  c *= 1 + var;
  // Blotchy redness.
  double red = std::max(0.0, Noise(u, v, 12, seed_ + 3));
  c += Eigen::Vector3d(0.06, -0.02, -0.02) * red;
  // Pores: darker with depth (a 0.05 mm pore is ~12 % darker).
  double pore = std::min(0.0, footprint_mm > 0 ? detail_.FilteredMm(u, v, {}, footprint_mm) : detail_.StaticMm(u, v));
  c *= 1 + 2.5 * pore;
  // Freckles: sparse small brown spots.
  if (freckles_ > 0) {
    double cell = 1.0 / std::sqrt(freckles_) * 10 / mm_per_uv_;  // freckle spacing in UV
    int ix = static_cast<int>(std::floor(u / cell)), iy = static_cast<int>(std::floor(v / cell));
    double h = Hash2(ix, iy, seed_ + 4);
    if (h < 0.5) {
      double px = (ix + Hash2(ix, iy, seed_ + 5)) * cell, py = (iy + Hash2(ix, iy, seed_ + 6)) * cell;
      double r = (0.4 + 0.6 * h) / mm_per_uv_;
      double q = ((u - px) * (u - px) + (v - py) * (v - py)) / (r * r);
      if (q < 4) c = c.cwiseProduct(Eigen::Vector3d(1 - 0.25 * std::exp(-q), 1 - 0.32 * std::exp(-q), 1 - 0.38 * std::exp(-q)));
    }
  }
  // Vellus hair follicles: orifices 0.06-0.1 mm across, up to 15 % darker, at follicle_density_ per mm^2
  // on a jittered grid (one per cell, kept inside it). Under a sample of about 0.2 mm they are gone:
  // their mean darkening is then ~0.2 % (area fraction ~1.5 % x contrast), below the sensor's noise.
  const double fol = footprint_mm <= 0 ? 1.0 : std::clamp((0.2 - footprint_mm) / 0.1, 0.0, 1.0);
  if (fol > 0) {
    const double cell = 1.0 / std::sqrt(follicle_density_) / mm_per_uv_;
    const int ix = static_cast<int>(std::floor(u / cell)), iy = static_cast<int>(std::floor(v / cell));
    const double px = (ix + 0.15 + 0.7 * Hash2(ix, iy, seed_ + 8)) * cell, py = (iy + 0.15 + 0.7 * Hash2(ix, iy, seed_ + 9)) * cell;
    const double r = (0.03 + 0.02 * Hash2(ix, iy, seed_ + 10)) / mm_per_uv_;
    const double q = ((u - px) * (u - px) + (v - py) * (v - py)) / (r * r);
    if (q < 9) c *= 1 - fol * 0.15 * std::exp(-q);
  }
  if (lips) c = c.cwiseProduct(Eigen::Vector3d(0.95, 0.62, 0.62));
  if (bd < 4) {
    double hair = 0.5 + 0.5 * std::sin(u * mm_per_uv_ * 9.0 + 3 * Noise(u, v, 1, seed_ + 7));
    c *= 1 - 0.55 * (1 - bd / 4) * (0.6 + 0.4 * hair);
  }
  return c.cwiseMax(0.0).cwiseMin(1.0);
}

}  // namespace facerig::sim
