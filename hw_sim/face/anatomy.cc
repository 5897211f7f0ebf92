#include "hw_sim/face/anatomy.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>

#include "common/base/parallel.h"
#include "hw_sim/face/dense_mesh.h"

namespace facerig::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

uint64_t Mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
uint64_t Hash(const std::string& s) { return std::hash<std::string>{}(s); }

Eigen::Vector3d LandmarkRest(const IctModel& m, const RestFrame& rest, int l) {
  return rest.V.row(m.landmarks[l]).transpose();
}

}  // namespace

Eigen::MatrixXd EvaluateBumps(const std::vector<Bump>& bumps, const Eigen::MatrixXd& P, const Eigen::MatrixXd& N) {
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(P.rows(), 3);
  if (bumps.empty()) return D;
  ParallelFor(static_cast<int>(P.rows()), [&](int i) {
    const Eigen::Vector3d x = P.row(i).transpose(), n = N.row(i).transpose();
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    for (const Bump& b : bumps) {
      const double r2 = (x - b.centre).squaredNorm(), s2 = b.radius_mm * b.radius_mm;
      if (r2 > 9 * s2) continue;
      const double w = std::exp(-0.5 * r2 / s2);
      const Eigen::Vector3d t = b.tangent_mm - b.tangent_mm.dot(n) * n;
      d += w * (b.normal_mm * n + t);
    }
    D.row(i) = d.transpose();
  });
  return D;
}

RestFrame MakeRestFrame(const IctModel& m) {
  RestFrame r;
  r.V = m.neutral * kMmPerCm;
  r.N = VertexNormals(r.V, m.triangles);
  return r;
}

Anatomy MakeAnatomy(const IctModel& m, const RestFrame& rest, const Subject& s) {
  Anatomy a;
  std::mt19937_64 rng(Mix(s.seed * 31 + 7));
  std::normal_distribution<double> n01(0, 1);
  std::uniform_real_distribution<double> u01(0, 1);
  std::uniform_int_distribution<int> face_vertex(0, IctRegions::kFaceEnd);
  auto tangent = [&](double sd) { return Eigen::Vector3d(sd * n01(rng), sd * n01(rng), sd * n01(rng)); };
  // Random smooth field over the face.
  for (int k = 0; k < 24; ++k) {
    Bump b;
    b.centre = rest.V.row(face_vertex(rng)).transpose();
    b.radius_mm = 8 + 17 * u01(rng);
    b.normal_mm = 0.8 * n01(rng);
    b.tangent_mm = tangent(0.25 / std::sqrt(2.0));
    a.shape.push_back(b);
  }
  auto feature = [&](const Eigen::Vector3d& c, double r, double sd) {
    Bump b;
    b.centre = c;
    b.radius_mm = r;
    b.normal_mm = sd * n01(rng);
    a.shape.push_back(b);
    return &a.shape.back();
  };
  feature(LandmarkRest(m, rest, 30), 9, 1.2);  // nose tip
  for (int l : {31, 35}) {                     // alae: widening along x, each side its own
    Bump* b = feature(LandmarkRest(m, rest, l), 6, 0.8);
    const double out = LandmarkRest(m, rest, l).x() > LandmarkRest(m, rest, 33).x() ? 1 : -1;
    b->tangent_mm = Eigen::Vector3d(out * 0.8 * n01(rng), 0, 0);
  }
  feature(LandmarkRest(m, rest, 51), 8, 0.8);                                          // upper lip
  feature(LandmarkRest(m, rest, 57), 8, 0.8);                                          // lower lip
  feature(LandmarkRest(m, rest, 8), 14, 1.2);                                          // chin
  for (int l : {37, 38, 43, 44}) feature(LandmarkRest(m, rest, l), 6, 0.4);            // upper eyelids
  feature(0.6 * LandmarkRest(m, rest, 1) + 0.4 * LandmarkRest(m, rest, 36), 18, 1.0);  // cheekbones
  feature(0.6 * LandmarkRest(m, rest, 15) + 0.4 * LandmarkRest(m, rest, 45), 18, 1.0);
  {
    Bump* b = feature(LandmarkRest(m, rest, 30), 12, 0);  // nose deviation
    b->tangent_mm = Eigen::Vector3d(0.6 * n01(rng), 0, 0);
  }
  // Ears: the skin's lateral extremes at eye height, each side its own.
  const double eye_y = 0.5 * (LandmarkRest(m, rest, 36).y() + LandmarkRest(m, rest, 45).y());
  int left = -1, right = -1;
  for (int v = 0; v <= IctRegions::kSkinEnd; ++v) {
    if (std::abs(rest.V(v, 1) - eye_y) > 25) continue;
    if (left < 0 || rest.V(v, 0) > rest.V(left, 0)) left = v;
    if (right < 0 || rest.V(v, 0) < rest.V(right, 0)) right = v;
  }
  for (int v : {left, right}) {
    if (v >= 0) feature(rest.V.row(v).transpose(), 22, 2.0);
  }
  // Soft tissue: each blendshape's own regional gain.
  for (const std::string& name : m.expression_names) {
    std::mt19937_64 r2(Mix(s.seed ^ Hash(name) * 3));
    std::normal_distribution<double> g(0, 0.3);
    std::uniform_real_distribution<double> u(0, 1);
    std::vector<Bump>& gains = a.tissue[name];
    for (int k = 0; k < 3; ++k) {
      Bump b;
      b.centre = rest.V.row(std::uniform_int_distribution<int>(0, IctRegions::kFaceEnd)(r2)).transpose();
      b.radius_mm = 15 + 20 * u(r2);
      b.normal_mm = g(r2);
      gains.push_back(b);
    }
  }
  return a;
}

Performance MakePerformance(const IctModel& m, const RestFrame& rest, const Subject& s, const ExpressionDef* e,
                            uint64_t take, const RealismOptions& o) {
  Performance p;
  p.weights = EffectiveWeights(s, e);
  const std::string name = e ? e->name : "neutral";
  std::mt19937_64 rng(Mix(s.seed ^ Mix(Hash(name) + 0x5851F42D4C957F2Dull * (take + 1))));
  std::normal_distribution<double> n01(0, 1);
  std::uniform_real_distribution<double> u01(0, 1);
  if (o.performance) {
    for (auto& [k, w] : p.weights) w = std::clamp(w * (1 + 0.08 * n01(rng)) + 0.03 * n01(rng), 0.0, 1.0);
    const double extra_max = e && !e->weights.empty() ? 0.12 : 0.04;
    std::uniform_int_distribution<size_t> pick(0, m.expression_names.size() - 1);
    for (int k = 0, tries = 0; k < 3 && tries < 100; ++tries) {
      const std::string& b = m.expression_names[pick(rng)];
      if (p.weights.count(b)) continue;
      p.weights[b] = extra_max * u01(rng);
      ++k;
    }
    p.asymmetry = 0.12 * n01(rng);
    // Correctives: a pair's anatomy is the subject's (seeded by subject and pair), its weight the take's.
    for (auto a = p.weights.begin(); a != p.weights.end(); ++a) {
      for (auto b = std::next(a); b != p.weights.end(); ++b) {
        if (a->second <= 0.15 || b->second <= 0.15) continue;
        auto ia = m.expression.find(a->first), ib = m.expression.find(b->first);
        if (ia == m.expression.end() || ib == m.expression.end()) continue;
        int best = 0;
        float most = -1;
        for (int v = 0; v <= IctRegions::kFaceEnd; ++v) {
          float d = ia->second.row(v).norm() + ib->second.row(v).norm();
          if (d > most) most = d, best = v;
        }
        std::mt19937_64 r2(Mix(s.seed ^ (Hash(a->first) * 5 + Hash(b->first) * 7)));
        Bump c;
        c.centre = rest.V.row(best).transpose();
        c.radius_mm = 10;
        c.normal_mm = a->second * b->second * std::normal_distribution<double>(0, 1.0)(r2);
        p.correctives.push_back(c);
      }
    }
  }
  if (o.head_pose) {
    const double deg = kPi / 180;
    const double yaw = (30 * u01(rng) - 15) * deg, pitch = (20 * u01(rng) - 10) * deg,
                 roll = (20 * u01(rng) - 10) * deg;
    p.R = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
           Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
              .toRotationMatrix();
    p.t = Eigen::Vector3d(60 * u01(rng) - 30, 60 * u01(rng) - 30, 60 * u01(rng) - 30);
  }
  return p;
}

}  // namespace facerig::sim
