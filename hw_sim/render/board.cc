#include "hw_sim/render/board.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>

#include "common/base/hash.h"

namespace facerig::sim {

namespace {
constexpr double kPi = 3.14159265358979323846;

// The integral of the square wave s(p) = +1 on [2k, 2k+1), -1 on [2k+1, 2k+2), from 0 to p.
double SquareWaveIntegral(double p) {
  double m = p - 2 * std::floor(p / 2);
  return m < 1 ? m : 2 - m;
}
// s averaged over [p - w/2, p + w/2] (w in periods of one square).
double FilteredSquareWave(double p, double w) {
  if (w < 1e-6) return (static_cast<int64_t>(std::floor(p)) % 2 == 0) ? 1.0 : -1.0;
  return (SquareWaveIntegral(p + w / 2) - SquareWaveIntegral(p - w / 2)) / w;
}
// The fraction of [p - w/2, p + w/2] inside [0, n].
double FilteredInside(double p, double w, double n) {
  if (w < 1e-6) return p >= 0 && p <= n ? 1.0 : 0.0;
  return std::clamp((std::min(p + w / 2, n) - std::max(p - w / 2, 0.0)) / w, 0.0, 1.0);
}
}  // namespace

BoardScene::BoardScene(const IntrinsicsBoard& spec, const RigCamera& cam, const Eigen::Vector3d& aim, int shot,
                       uint64_t seed, const BoardPlacement& pl)
    : spec_(spec), shot_(shot) {
  std::normal_distribution<double> n01(0, 1);
  std::uniform_real_distribution<double> u01(0, 1);
  std::mt19937_64 board(Mix64(seed * 0xB0A2D5ULL + 3));  // the one physical board of the rig
  scale_ = 1 + pl.scale_sd * n01(board);
  sag_ = pl.sag_sd_mm * n01(board);
  std::mt19937_64 rng(Mix64(seed * 0x9E3779B1ULL ^ Mix64(static_cast<uint64_t>(cam.index) * 131 + 17)));
  const double phi0 = 2 * kPi * u01(rng);  // where this body's sequence starts turning
  rng.seed(Mix64(seed * 0x9E3779B1ULL ^ Mix64(static_cast<uint64_t>(cam.index) * 131 + 17 + 977 * (shot + 1))));

  const double W = spec.width_mm() * scale_, H = spec.height_mm() * scale_;
  double d = cam.ToCamera(aim).z() * (pl.distance_min + (pl.distance_max - pl.distance_min) * u01(rng));
  const double tilt =
      (shot == 0 ? 5 * u01(rng) : pl.tilt_min_deg + (pl.tilt_max_deg - pl.tilt_min_deg) * u01(rng)) * kPi / 180;
  const double phi = phi0 + shot * 2.39996 + 0.2 * n01(rng);  // golden-angle steps: tilts all round
  const double roll = pl.roll_sd_deg * kPi / 180 * n01(rng);
  const Eigen::Matrix3d Rb = (Eigen::AngleAxisd(tilt, Eigen::Vector3d(std::cos(phi), std::sin(phi), 0)) *
                              Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
                                 .toRotationMatrix();  // camera_from_board (identity: facing the body)
  const double psi = 2 * kPi * u01(rng);
  double off = shot == 0 ? 0.0 : 0.25 + (pl.offset_max - 0.25) * u01(rng);
  // Move the board towards the centre, then back, until its whole field is in view with a 2 % margin.
  Eigen::Vector3d P;
  for (int it = 0; it < 60; ++it) {
    Eigen::Vector2d px(cam.cx + off * std::cos(psi) * cam.width / 2, cam.cy + off * std::sin(psi) * cam.height / 2);
    Eigen::Vector2d xy = cam.Undistort(Eigen::Vector2d((px.x() - cam.cx) / cam.fx, (px.y() - cam.cy) / cam.fy));
    P = Eigen::Vector3d(xy.x(), xy.y(), 1) * d;
    bool inside = true;
    for (int k = 0; k < 8 && inside; ++k) {
      double a = k * kPi / 4;
      Eigen::Vector3d q(std::clamp(1.5 * std::cos(a), -1.0, 1.0) * W / 2,
                        std::clamp(1.5 * std::sin(a), -1.0, 1.0) * H / 2, 0);
      Eigen::Vector3d x = P + Rb * q;
      Eigen::Vector2d n(x.x() / x.z(), x.y() / x.z());
      Eigen::Vector2d nd = cam.Distort(n);
      double u = cam.fx * nd.x() + cam.cx, v = cam.fy * nd.y() + cam.cy;
      inside =
          x.z() > 0 && u > 0.02 * cam.width && u < 0.98 * cam.width && v > 0.02 * cam.height && v < 0.98 * cam.height;
    }
    if (inside) break;
    if (off > 0.05) {
      off *= 0.8;
    } else {
      d *= 1.05;
    }
  }
  R_ = cam.R.transpose() * Rb;
  center_ = cam.R.transpose() * (P - cam.t);

  // The field as a grid of 8 mm quads (distortion bends edges only at vertices: under 2 px at full
  // resolution), UVs in the field's nominal mm from its top-left corner.
  const int nx = std::max(2, static_cast<int>(std::ceil(spec.width_mm() / 8))),
            ny = std::max(2, static_cast<int>(std::ceil(spec.height_mm() / 8)));
  Eigen::MatrixXd V((nx + 1) * (ny + 1), 3), N(V.rows(), 3), UV(V.rows(), 2);
  const Eigen::Vector3d normal = R_ * Eigen::Vector3d(0, 0, -1);  // towards the body
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      const int k = j * (nx + 1) + i;
      const double x = (static_cast<double>(i) / nx - 0.5) * spec.width_mm(),
                   y = (static_cast<double>(j) / ny - 0.5) * spec.height_mm();
      V.row(k) = BoardToWorld(x, y).transpose();
      N.row(k) = normal.transpose();
      UV.row(k) << x + spec.width_mm() / 2, y + spec.height_mm() / 2;
    }
  }
  Eigen::MatrixXi F(2 * nx * ny, 3);
  for (int j = 0, t = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 1, e = c + 1;
      F.row(t++) << a, c, b;
      F.row(t++) << b, c, e;
    }
  }
  mesh_ = std::make_unique<RenderMesh>();
  mesh_->Append(V, F, F, UV, Material::kSkin, &N);
  const double sq = spec.square_mm;
  const int cols = spec.columns, rows = spec.rows;
  renderer_ = std::make_unique<Renderer>(mesh_.get(), [sq, cols, rows](double u, double v, double footprint_mm) {
    // Squares: (cols + 1) x (rows + 1) from one square in; square (0, 0) black.
    const double p = u / sq - 1, q = v / sq - 1, w = footprint_mm / sq;
    const double inside = FilteredInside(p, w, cols + 1) * FilteredInside(q, w, rows + 1);
    const double black = 0.5 * (1 + FilteredSquareWave(p, w) * FilteredSquareWave(q, w));
    const double a = 0.80 - (0.80 - 0.04) * inside * black;
    SkinSample s;
    s.albedo = Eigen::Vector3d(a, a, a * 0.98);
    return s;
  });
}

Eigen::Vector3d BoardScene::BoardToWorld(double x, double y) const {
  const double W = spec_.width_mm(), H = spec_.height_mm();
  const double z = sag_ * (1 - std::pow(2 * x / W, 2)) * (1 - std::pow(2 * y / H, 2));
  return R_ * Eigen::Vector3d(x * scale_, y * scale_, z) + center_;
}

Eigen::MatrixXd BoardScene::Corners() const {
  Eigen::MatrixXd C(spec_.columns * spec_.rows, 3);
  for (int r = 0; r < spec_.rows; ++r) {
    for (int c = 0; c < spec_.columns; ++c) {
      const double x = spec_.square_mm * (c + 2) - spec_.width_mm() / 2,
                   y = spec_.square_mm * (r + 2) - spec_.height_mm() / 2;
      C.row(r * spec_.columns + c) = BoardToWorld(x, y).transpose();
    }
  }
  return C;
}

}  // namespace facerig::sim
