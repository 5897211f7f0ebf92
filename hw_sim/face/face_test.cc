#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "hw_sim/face/albedo.h"
#include "hw_sim/face/dense_mesh.h"
#include "hw_sim/face/detail.h"
#include "hw_sim/face/subject.h"

namespace facerig::sim {
namespace {
namespace fs = std::filesystem;

const IctModel& Model() {
  static const IctModel m = [] {
    auto r = LoadIctModel(DefaultIctDir());
    EXPECT_TRUE(r.ok()) << r.error().ToString();
    return std::move(r).value();
  }();
  return m;
}

std::vector<ExpressionDef> Exprs() {
  auto e = LoadExpressions(fs::path(FACERIG_SOURCE_DIR) / "config/expressions.json", Model().expression_names);
  EXPECT_TRUE(e.ok()) << e.error().ToString();
  return e.value_or({});
}

TEST(IctModel, LoadsTopologyModesAndLandmarks) {
  const IctModel& m = Model();
  EXPECT_EQ(m.num_vertices(), 26719);
  EXPECT_EQ(m.identity.size(), 100u);
  EXPECT_EQ(m.expression.size(), 53u);
  EXPECT_EQ(m.landmarks.size(), 68u);
  EXPECT_EQ(m.landmarks[0], 1225);
  // 25,836 quads + 548 triangles -> 52,220 triangles.
  EXPECT_EQ(m.triangles.rows(), 2 * 25836 + 548);
  // Head about 25 cm wide (cm units as stored).
  double width = m.neutral.col(0).maxCoeff() - m.neutral.col(0).minCoeff();
  EXPECT_GT(width, 15);
  EXPECT_LT(width, 35);
  EXPECT_FALSE(LoadIctModel("/nonexistent").ok());
}

TEST(Expressions, TwentyFaceScapeExpressionsOverModelBlendshapes) {
  auto e = Exprs();
  ASSERT_EQ(e.size(), 20u);
  EXPECT_NE(FindExpression(e, "brow_lower"), nullptr);
  EXPECT_TRUE(FindExpression(e, "neutral")->weights.empty());
}

TEST(Subject, SeededAndIdentityDependentExpressions) {
  Subject a = MakeSubject(7, 100), b = MakeSubject(7, 100), c = MakeSubject(8, 100);
  EXPECT_EQ(a.identity, b.identity);
  EXPECT_NE(a.identity, c.identity);
  auto e = Exprs();
  auto wa = EffectiveWeights(a, FindExpression(e, "smile"));
  auto wc = EffectiveWeights(c, FindExpression(e, "smile"));
  EXPECT_NE(wa.at("mouthSmile_L"), wc.at("mouthSmile_L"));
  Subject zero = a;
  zero.identity.setZero();
  Eigen::MatrixXd x = BaseMeshMm(Model(), zero, nullptr);
  EXPECT_NEAR((x - Model().neutral * 10).cwiseAbs().maxCoeff(), 0, 1e-9);
  Eigen::MatrixXd s = BaseMeshMm(Model(), a, FindExpression(e, "mouth_stretch"));
  Eigen::MatrixXd n = BaseMeshMm(Model(), a, nullptr);
  EXPECT_GT((s - n).rowwise().norm().maxCoeff(), 5.0);  // the jaw opens by more than 5 mm
}

TEST(Detail, MagnitudesInTheirDocumentedRanges) {
  const IctModel& m = Model();
  Subject s = MakeSubject(3, 100);
  auto exprs = Exprs();
  Eigen::MatrixXd base = BaseMeshMm(m, s, nullptr);
  DetailField field(m, s, base);
  EXPECT_GT(field.mm_per_uv(), 100);  // a face is a few hundred mm of surface across its UV chart
  EXPECT_LT(field.mm_per_uv(), 2000);
  DenseMesh d = Subdivide(m, base, m.TrianglesInRange(0, IctRegions::kSkinEnd), 1);
  double smin = 0, smax = 0;
  for (int i = 0; i < d.vertex_uv.rows(); ++i) {
    double st = field.StaticMm(d.vertex_uv(i, 0), d.vertex_uv(i, 1));
    smin = std::min(smin, st);
    smax = std::max(smax, st);
  }
  EXPECT_GE(smin, kStaticMinMm);
  EXPECT_LE(smax, kStaticMaxMm);
  EXPECT_LT(smin, -0.02);  // pores are there
  for (const auto& e : exprs) {
    auto w = EffectiveWeights(s, &e);
    double lo = 0, hi = -1;
    for (int i = 0; i < d.vertex_uv.rows(); i += 3) {
      double t = field.TotalMm(d.vertex_uv(i, 0), d.vertex_uv(i, 1), w);
      lo = std::min(lo, t);
      hi = std::max(hi, t);
    }
    EXPECT_GE(lo, kTotalMinMm) << e.name;
    EXPECT_LE(hi, kTotalMaxMm) << e.name;
    if (e.name == "smile" || e.name == "brow_raiser" || e.name == "grin") {
      EXPECT_LT(lo, -0.15) << e.name << ": expression wrinkles should appear";
    }
  }
  // Displacement moves vertices along normals by exactly d.
  Displace(&d, field, {});
  Eigen::VectorXd moved = (d.positions - d.base).rowwise().norm();
  EXPECT_NEAR((moved - d.displacement_mm.cwiseAbs()).cwiseAbs().maxCoeff(), 0, 1e-9);
}

// The true TU position of a model vertex is where its control normal meets the subdivided skin
// (DenseMesh::model_triangle): along the normal from the control vertex, by as much as Loop's own
// vertex rule moves it along the normal, without the rule's slide along the skin.
TEST(DenseSkin, TrueTuPositionsLieAlongTheControlNormals) {
  const IctModel& m = Model();
  const Subject s = MakeSubject(5, 100);
  const Eigen::MatrixXd base = BaseMeshMm(m, s, nullptr);
  const auto tris = m.TrianglesInRange(0, IctRegions::kSkinEnd);
  Eigen::MatrixXi F0(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t k = 0; k < tris.size(); ++k) F0.row(static_cast<Eigen::Index>(k)) = m.triangles.row(tris[k]);
  const Eigen::MatrixXd N = VertexNormals(base, F0);
  for (int levels : {2, 3}) {
    const DenseMesh d = Subdivide(m, base, tris, levels);
    double tangential = 0, slide = 0, normal_diff = 0;  // mm^2 sums
    int count = 0, off = 0;
    for (int v = 0; v <= IctRegions::kFaceEnd; ++v) {
      if (d.model_triangle[v] < 0) continue;
      const Eigen::Vector3d n = N.row(v).transpose().normalized();
      const Eigen::Vector3d q = d.AtModelVertex(d.base, v).transpose() - base.row(v).transpose();
      const Eigen::Vector3d l = (d.base.row(d.from_model[v]) - base.row(v)).transpose();  // Loop's own point
      tangential += (q - q.dot(n) * n).squaredNorm();
      slide += (l - l.dot(n) * n).squaredNorm();
      normal_diff += std::pow(q.dot(n) - l.dot(n), 2);
      off += (q - q.dot(n) * n).norm() > 0.05;
      ++count;
    }
    double lm_max = 0;
    int lm_worst = -1;
    for (int l = 0; l < 68; ++l) {
      const int v = m.landmarks[l];
      const double dl = (d.AtModelVertex(d.base, v) - d.base.row(d.from_model[v])).norm();
      if (dl > lm_max) {
        lm_max = dl;
        lm_worst = l;
      }
    }
    std::printf("levels %d: landmarks moved from Loop's point by at most %.3f mm (%d)\n", levels, lm_max, lm_worst);
    tangential = std::sqrt(tangential / count);
    slide = std::sqrt(slide / count);
    normal_diff = std::sqrt(normal_diff / count);
    std::printf(
        "levels %d: %d face vertices, %d more than 0.05 mm off their control normal; along the skin %.4f mm "
        "rms (Loop's rule %.3f), height differs from Loop's point by %.4f mm rms\n",
        levels, count, off, tangential, slide, normal_diff);
    EXPECT_GT(slide, 0.2);                // what Loop's rule slides on the ICT face
    EXPECT_LT(tangential, 0.05 * slide);  // on the control normal (clamped at the lids' and lips' edges)
    EXPECT_LT(off, count / 100);
    // The height: Loop's point lies on the smooth surface dt along the skin from the normal's foot;
    // on a surface of curvature k the two heights differ by about k dt^2 / 2: under 0.01 mm on the
    // cheeks (dt ~ 0.35 mm, k < 0.1 / mm), up to ~0.05 mm at the lips, lids and nostrils (k ~ 1 / mm).
    EXPECT_LT(normal_diff, 0.02);
  }
}

TEST(Albedo, InRangeWithRedderLips) {
  const IctModel& m = Model();
  Subject s = MakeSubject(5, 100);
  Eigen::MatrixXd base = BaseMeshMm(m, s, nullptr);
  DetailField field(m, s, base);
  AlbedoField alb(m, s, field);
  // UV of an upper-lip landmark (51) and of a cheek vertex near landmark 1 shifted inwards.
  auto uv_of = [&](int v) -> Eigen::Vector2d {
    for (int f = 0; f < m.triangles.rows(); ++f)
      for (int k = 0; k < 3; ++k)
        if (m.triangles(f, k) == v) return m.uvs.row(m.triangle_uvs(f, k));
    return {0, 0};
  };
  Eigen::Vector2d lip = 0.5 * (uv_of(m.landmarks[51]) + uv_of(m.landmarks[62]));
  Eigen::Vector2d cheek = 0.5 * (uv_of(m.landmarks[2]) + uv_of(m.landmarks[31]));
  Eigen::Vector3d a = alb.At(lip.x(), lip.y()), b = alb.At(cheek.x(), cheek.y());
  EXPECT_LT(a.y() / a.x(), b.y() / b.x());  // lips are redder
  for (int i = 0; i < 1000; ++i) {
    Eigen::Vector3d c = alb.At(i / 1000.0, (i * 7 % 1000) / 1000.0);
    EXPECT_GE(c.minCoeff(), 0);
    EXPECT_LE(c.maxCoeff(), 1);
  }
}

// Follicles (albedo.h): one per cell of a jittered grid at 2.0-3.8 per mm^2, each darkening by
// 0.15 f exp(-q), q = d^2 / r^2, r in [0.03, 0.05] mm, f = clamp((0.2 - footprint) / 0.1, 0, 1).
// A 0.15 mm sample sees them at f = 1/2 and no pores (faded by then), a 0.2 mm one neither, so their
// ratio isolates the follicles: darker by more than 5 % where q < ln 1.5, pi ln1.5 r^2 per follicle,
// a fraction of the skin within [2.0 pi ln1.5 0.03^2, 3.8 pi ln1.5 0.05^2] = [0.23 %, 1.21 %] whatever
// the draws. From 0.2 mm on, nothing changes.
TEST(Albedo, FolliclesAtTheirDensityAndGoneUnderTheirSize) {
  const IctModel& m = Model();
  Subject s = MakeSubject(5, 100);
  DetailField field(m, s, BaseMeshMm(m, s, nullptr));
  AlbedoField alb(m, s, field);
  const double mm = field.mm_per_uv(), u0 = 0.3, v0 = 0.5;  // a 10 x 10 mm square of UV-mm
  int dark = 0, n = 0;
  for (int j = 0; j < 1000; ++j) {
    for (int i = 0; i < 1000; ++i) {
      const double u = u0 + i * 0.01 / mm, v = v0 + j * 0.01 / mm;
      const Eigen::Vector3d sharp = alb.At(u, v, 0.15), blurred = alb.At(u, v, 0.2);
      ASSERT_EQ(blurred, alb.At(u, v, 0.3));
      dark += sharp.y() < 0.95 * blurred.y();
      ++n;
    }
  }
  const double k = 3.141592653589793 * std::log(1.5);
  const double frac = static_cast<double>(dark) / n;
  std::printf("follicles darken %.3f %% of the skin by more than 5 %% at half contrast\n", 100 * frac);
  EXPECT_GT(frac, 2.0 * k * 0.03 * 0.03);
  EXPECT_LT(frac, 3.8 * k * 0.05 * 0.05);
}

}  // namespace
}  // namespace facerig::sim
