#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <random>

#include "common/fs/atomic_file.h"
#include "recon/bilinear/bilinear_model.h"
#include "recon/rig/rig_io.h"

namespace facerig::recon {
namespace {

std::filesystem::path Tmp(const std::string& name) {
  auto d = std::filesystem::temp_directory_path() / ("facerig_bilinear_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d / name;
}

// A synthetic identity unfolding with known structure: a mean face plus r identity directions with
// decreasing scale, plus white noise of sd `noise_mm`: X = 1 mean^T + Z diag(s) W + E.
Eigen::MatrixXd Synthetic(int N, int V, int r, double noise_mm, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  const int64_t M = static_cast<int64_t>(kModelExpressions) * 3 * V;
  Eigen::RowVectorXd mean(M);
  for (int64_t j = 0; j < M; ++j) mean[j] = 80 * g(rng);
  Eigen::MatrixXd W(r, M), Z(N, r);
  for (int k = 0; k < r; ++k) {
    for (int64_t j = 0; j < M; ++j) W(k, j) = g(rng) * 4.0 / (1 + k);
  }
  for (int n = 0; n < N; ++n) {
    for (int k = 0; k < r; ++k) Z(n, k) = g(rng);
  }
  Eigen::MatrixXd X = (Z * W).rowwise() + mean;
  for (int n = 0; n < N; ++n) {
    for (int64_t j = 0; j < M; ++j) X(n, j) += noise_mm * g(rng);
  }
  return X;
}

ModelOptions Opt(int K) {
  ModelOptions o;
  o.identity_rank = K;
  o.chunk = 4096;  // several chunks even at test size
  return o;
}

TEST(Bilinear, ExactAtFullRankAndErrorFallsWithRank) {
  const int N = 24, V = 60;
  auto src = MatrixSource(Synthetic(N, V, 10, 0.05, 7));
  double last = 1e300;
  for (int K : {1, 2, 4, 8, 12, 24}) {
    auto m = BuildModel(*src, Opt(K));
    ASSERT_TRUE(m.ok()) << m.error().ToString();
    ASSERT_EQ(m->rank(), K);
    double rms = 0;
    for (int n = 0; n < N; ++n) rms += *ReconstructionRmsMm(*m, *src, n);
    rms /= N;
    EXPECT_LE(rms, last + 1e-9) << "K " << K;
    last = rms;
    if (K == 24) {
      EXPECT_LT(rms, 1e-3);  // all identities kept: exact up to the float32 core
    }
    if (K == 12) {
      // r = 10 directions + the mean are spanned: what is left is the noise, whose per-vertex rms is
      // sqrt(3) sd; its sampling sd over 24 x 9,360 coordinates is 0.15 %, so 1 % is > 6 sd.
      EXPECT_LT(rms, std::sqrt(3.0) * 0.05 * 1.01);
    }
  }
  // Subject n's shape e through the loader's formula: C_e u_n.
  auto m = BuildModel(*src, Opt(N));
  ASSERT_TRUE(m.ok());
  Eigen::MatrixXd X = Synthetic(N, V, 10, 0.05, 7);
  for (int n : {0, 5, 23}) {
    for (int e : {0, 17, 51}) {
      Eigen::MatrixXd B = m->Shape(m->identity.row(n).transpose(), e);
      for (int v = 0; v < V; ++v) {
        for (int c = 0; c < 3; ++c) ASSERT_NEAR(B(v, c), X(n, e * 3 * V + 3 * v + c), 2e-3);
      }
    }
  }
  EXPECT_NEAR(m->Explained(), 1.0, 1e-12);
  EXPECT_EQ(m->id_mean.size(), N);
}

// Adding a subject to an N-1 model equals building the N model: the Gram differs only in the
// summation order of its new row (relative 1e-15 per entry), so eigenvalues agree to ~1e-12 relative
// and identity factors to (perturbation / eigengap) ~ 1e-10; the float32 core to its rounding.
TEST(Bilinear, IncrementalUpdateAgreesWithRebuild) {
  const int N = 20, V = 50, K = 8;
  Eigen::MatrixXd X = Synthetic(N, V, 12, 0.1, 11);
  std::vector<std::string> ids;
  for (int n = 0; n < N; ++n) ids.push_back("S" + std::to_string(n));
  auto first = MatrixSource(X.topRows(N - 1), std::vector<std::string>(ids.begin(), ids.end() - 1));
  auto all = MatrixSource(X, ids);
  auto m0 = BuildModel(*first, Opt(K));
  ASSERT_TRUE(m0.ok());
  auto up = UpdateModel(*m0, *all, Opt(K));
  ASSERT_TRUE(up.ok()) << up.error().ToString();
  auto full = BuildModel(*all, Opt(K));
  ASSERT_TRUE(full.ok());
  EXPECT_EQ(up->subjects, full->subjects);
  EXPECT_LT((up->gram - full->gram).cwiseAbs().maxCoeff() / full->gram.cwiseAbs().maxCoeff(), 1e-13);
  EXPECT_LT(((up->eigenvalues - full->eigenvalues).array() / full->eigenvalues(0)).abs().maxCoeff(), 1e-12);
  EXPECT_LT((up->identity - full->identity).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((up->core - full->core).cwiseAbs().maxCoeff() / full->core.cwiseAbs().maxCoeff(), 1e-6);
  // Bad updates leave the model alone and say why.
  auto dup = MatrixSource(Eigen::MatrixXd(X.topRows(N)), [&] {
    auto d = std::vector<std::string>(ids.begin(), ids.end() - 1);
    d.push_back("S3");
    return d;
  }());
  auto e = UpdateModel(*m0, *dup, Opt(K));
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.error().code, ErrorCode::kAlreadyExists);
  auto other_topology = MatrixSource(Synthetic(N, V + 1, 3, 0.1, 1), ids);
  EXPECT_FALSE(UpdateModel(*m0, *other_topology, Opt(K)).ok());
  auto reordered = ids;
  std::swap(reordered[0], reordered[1]);
  EXPECT_FALSE(UpdateModel(*m0, *MatrixSource(X, reordered), Opt(K)).ok());
  EXPECT_FALSE(UpdateModel(*m0, *first, Opt(K)).ok());  // nothing new
}

TEST(Bilinear, ResultDoesNotDependOnTheThreadCount) {
  auto src = MatrixSource(Synthetic(30, 40, 6, 0.1, 9));
  ModelOptions one = Opt(10), two = Opt(10);
  one.threads = 1;
  two.threads = 2;
  auto a = BuildModel(*src, one), b = BuildModel(*src, two);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->gram, b->gram);
  EXPECT_EQ(a->identity, b->identity);
  EXPECT_EQ(a->core, b->core);
  EXPECT_EQ(a->gram, a->gram.transpose());
}

TEST(Bilinear, ModelFilesRoundTripAndRefuseDamage) {
  auto src = MatrixSource(Synthetic(6, 40, 4, 0.1, 3));
  auto m = BuildModel(*src, Opt(4));
  ASSERT_TRUE(m.ok());
  const auto p = Tmp("m.frbm");
  ASSERT_TRUE(WriteModelFile(p, *m).ok());
  auto r = ReadModelFile(p);
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  EXPECT_EQ(r->subjects, m->subjects);
  EXPECT_EQ((r->core - m->core).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_LT((r->identity - m->identity).cwiseAbs().maxCoeff(), 1e-15);
  std::string data = *ReadFile(p);
  data[data.size() / 2] ^= 1;
  ASSERT_TRUE(AtomicWriteFile(p, data).ok());
  auto bad = ReadModelFile(p);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code, ErrorCode::kCorrupt);
}

TEST(Bilinear, ReadsRigFiles) {
  const int V = 30;
  std::vector<std::filesystem::path> files;
  std::vector<RigResult> rigs;
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0, 1);
  for (int n = 0; n < 3; ++n) {
    RigResult r;
    r.neutral = Eigen::MatrixXd::NullaryExpr(V, 3, [&] { return 50 * g(rng); });
    for (int i = 0; i < kRigExpressions; ++i)
      r.delta.push_back(Eigen::MatrixXd::NullaryExpr(V, 3, [&] { return g(rng); }));
    r.expressions = {"smile"};
    r.weights = r.nominal = Eigen::MatrixXd::Zero(1, kRigExpressions);
    r.residual_mm = {0.1};
    files.push_back(Tmp("s" + std::to_string(n) + ".frrig"));
    ASSERT_TRUE(WriteRigFile(files.back(), "SUB" + std::to_string(n), r, {}).ok());
    rigs.push_back(r);
  }
  RigResult back;
  auto info = ReadRigFile(files[1], &back);
  ASSERT_TRUE(info.ok()) << info.error().ToString();
  EXPECT_EQ(info->subject, "SUB1");
  EXPECT_LT((back.Shape(7) - rigs[1].Shape(7)).cwiseAbs().maxCoeff(), 1e-4);
  auto src = RigFileSource(files);
  ASSERT_TRUE(src.ok()) << src.error().ToString();
  EXPECT_EQ((*src)->SubjectId(2), "SUB2");
  ASSERT_EQ((*src)->row_length(), 52 * 3 * V);
  std::vector<double> row(3 * V);
  ASSERT_TRUE((*src)->Read(2, 9 * 3 * V, 3 * V, row.data()).ok());  // subject 2, shape 9
  const Eigen::MatrixXd B9 = rigs[2].Shape(9);
  for (int v = 0; v < V; ++v) EXPECT_NEAR(row[3 * v + 1], B9(v, 1), 1e-4);
  auto m = BuildModel(**src, Opt(3));
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->vertices, V);
  // A rig of another topology is refused by name.
  RigResult small = rigs[0];
  small.neutral = small.neutral.topRows(10);
  for (auto& d : small.delta) d = d.topRows(10).eval();
  ASSERT_TRUE(WriteRigFile(Tmp("small.frrig"), "SMALL", small, {}).ok());
  auto mixed = RigFileSource({files[0], Tmp("small.frrig")});
  ASSERT_FALSE(mixed.ok());
  EXPECT_NE(mixed.error().ToString().find("topology"), std::string::npos);
}

// The colour part (colour_model.h) from rigs that carry colours: subjects without colours are left
// out, missing vertices are imputed with the others' mean, each colour subject is reproduced by its
// own coefficients (K = Nc - 1: exact up to the float32 basis), the coefficients have unit variance,
// and an update gives the same colour model as a build.
TEST(Bilinear, ColourModelFromTheRigsColours) {
  const int V = 40, N = 6;
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  Eigen::VectorXd base(3 * V), a(3 * V), b(3 * V);
  for (int i = 0; i < 3 * V; ++i) base[i] = 120 + 30 * g(rng), a[i] = 12 * g(rng), b[i] = 5 * g(rng);
  std::vector<std::filesystem::path> files;
  std::vector<RigResult> rigs;
  for (int n = 0; n < N; ++n) {
    RigResult r;
    r.neutral = Eigen::MatrixXd::NullaryExpr(V, 3, [&] { return 50 * g(rng); });
    for (int i = 0; i < kRigExpressions; ++i) r.delta.push_back(Eigen::MatrixXd::Zero(V, 3));
    r.expressions = {"smile"};
    r.weights = r.nominal = Eigen::MatrixXd::Zero(1, kRigExpressions);
    r.residual_mm = {0.1};
    if (n != 3) {  // subject 3's session had no texture
      const Eigen::VectorXd x =
          base + g(rng) * a + g(rng) * b + 2 * Eigen::VectorXd::NullaryExpr(3 * V, [&] { return g(rng); });
      r.colour_rgb.resize(V, 3);
      r.colour_valid.assign(V, 1);
      for (int v = 0; v < V; ++v) {
        for (int c = 0; c < 3; ++c) r.colour_rgb(v, c) = static_cast<float>(x[3 * v + c]);
      }
      r.colour_valid[static_cast<size_t>(n)] = 0;  // vertex n unseen by this subject's cameras
      r.colour_rgb.row(n).setZero();
      r.colour_valid[V - 1] = 0;  // nobody's texture has the last vertex
    }
    files.push_back(Tmp("c" + std::to_string(n) + ".frrig"));
    ASSERT_TRUE(WriteRigFile(files.back(), "COL" + std::to_string(n), r, {}).ok());
    rigs.push_back(r);
  }
  RigResult back;
  ASSERT_TRUE(ReadRigFile(files[1], &back).ok());
  EXPECT_EQ((back.colour_rgb - rigs[1].colour_rgb).cwiseAbs().maxCoeff(), 0.f);
  EXPECT_EQ(back.colour_valid, rigs[1].colour_valid);
  auto src = RigFileSource(files);
  ASSERT_TRUE(src.ok());
  auto m = BuildModel(**src, Opt(6));
  ASSERT_TRUE(m.ok()) << m.error().ToString();
  const ColourModel& cm = m->colour;
  ASSERT_EQ(cm.subjects, (std::vector<int>{0, 1, 2, 4, 5}));
  const int nc = 5;
  ASSERT_EQ(cm.rank(), nc - 1);
  EXPECT_EQ(cm.vertices_unseen, 1);
  EXPECT_EQ(cm.mean.segment<3>(3 * (V - 1)), Eigen::Vector3d::Constant(128));
  for (int j = 0; j < nc; ++j) {
    const RigResult& r = rigs[static_cast<size_t>(cm.subjects[j])];
    const Eigen::VectorXd x = cm.Evaluate(cm.weights.row(j).transpose());
    for (int v = 0; v < V - 1; ++v) {
      for (int c = 0; c < 3; ++c) {
        // A seen vertex is the subject's own colour; an unseen one the mean of those who saw it.
        const double want = r.colour_valid[static_cast<size_t>(v)] ? r.colour_rgb(v, c) : cm.mean[3 * v + c];
        EXPECT_NEAR(x[3 * v + c], want, 1e-3) << j << " " << v;
      }
    }
  }
  // The mean at vertex 0 is over the colour subjects that saw it (all but subject 0).
  double mean0 = 0;
  for (int n : {1, 2, 4, 5}) mean0 += rigs[static_cast<size_t>(n)].colour_rgb(0, 0);
  EXPECT_NEAR(cm.mean[0], mean0 / 4, 1e-4);
  // Unit-variance coefficients (mean 0 over the subjects), orthogonal components of size sd.
  for (int k = 0; k < cm.rank(); ++k) {
    EXPECT_NEAR(cm.weights.col(k).sum(), 0, 1e-9);
    EXPECT_NEAR(cm.weights.col(k).squaredNorm() / (nc - 1), 1, 1e-9);
    EXPECT_NEAR(cm.basis.col(k).cast<double>().norm(), cm.sd[k], 1e-4 * cm.sd[k]);
    if (k > 0) {
      EXPECT_LT(std::abs(cm.basis.col(k).dot(cm.basis.col(0))), 1e-3 * cm.sd[0] * cm.sd[k]);
    }
  }
  EXPECT_GT(cm.sd[0], cm.sd[cm.rank() - 1]);
  // colour_rank clips; files round-trip the colour part; an update equals a build.
  ModelOptions one = Opt(6);
  one.colour_rank = 1;
  auto m1 = BuildModel(**src, one);
  ASSERT_TRUE(m1.ok());
  EXPECT_EQ(m1->colour.rank(), 1);
  const auto p = Tmp("colour.frbm");
  ASSERT_TRUE(WriteModelFile(p, *m).ok());
  auto r = ReadModelFile(p);
  ASSERT_TRUE(r.ok()) << r.error().ToString();
  EXPECT_EQ(r->colour.subjects, cm.subjects);
  EXPECT_EQ(r->colour.vertices_unseen, 1);
  EXPECT_EQ((r->colour.basis - cm.basis).cwiseAbs().maxCoeff(), 0.f);
  EXPECT_LT((r->colour.weights - cm.weights).cwiseAbs().maxCoeff(), 1e-15);
  auto first = RigFileSource({files.begin(), files.begin() + 3});
  ASSERT_TRUE(first.ok());
  auto m3 = BuildModel(**first, Opt(6));
  ASSERT_TRUE(m3.ok());
  EXPECT_EQ(m3->colour.subjects, (std::vector<int>{0, 1, 2}));
  auto up = UpdateModel(*m3, **src, Opt(6));
  ASSERT_TRUE(up.ok()) << up.error().ToString();
  EXPECT_EQ(up->colour.subjects, cm.subjects);
  EXPECT_LT((up->colour.mean - cm.mean).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((up->colour.basis - cm.basis).cwiseAbs().maxCoeff(), 1e-4f);
  // A model without colour subjects has an empty colour part and still round-trips.
  auto plain = BuildModel(**RigFileSource({files[3]}), Opt(1));
  ASSERT_TRUE(plain.ok());
  EXPECT_TRUE(plain->colour.empty());
  ASSERT_TRUE(WriteModelFile(Tmp("plain.frbm"), *plain).ok());
  auto pr = ReadModelFile(Tmp("plain.frbm"));
  ASSERT_TRUE(pr.ok()) << pr.error().ToString();
  EXPECT_TRUE(pr->colour.empty());
}

}  // namespace
}  // namespace facerig::recon
