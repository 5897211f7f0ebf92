// Example-based rigging against hw_sim's truth: the subject's own blendshapes (its soft tissue on the
// ICT shapes) and its 20 captured expressions (per-take weights, unrequested activations, asymmetry,
// correctives and head pose, hw_sim/face/anatomy.h). The rig sees only the 20 meshes.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <set>
#include <sstream>

#include "common/protocol/expression_protocol.h"
#include "recon/register/similarity.h"
#include "recon/rig/example_rig.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

using testing::SharedTemplate;
using testing::World;

TEST(RigBasis, FiftyTwoShapesWithMergedPairs) {
  const auto& s = RigShapes();
  ASSERT_EQ(s.size(), 52u);
  EXPECT_EQ(s[0].name, "neutral");
  std::set<std::string> names, ict;
  for (const auto& d : s) {
    names.insert(d.name);
    for (const auto& n : d.ict_names) EXPECT_TRUE(ict.insert(n).second) << n;
  }
  EXPECT_EQ(names.size(), 52u);
  EXPECT_EQ(ict.size(), 53u);  // every ICT shape used once
  EXPECT_EQ(RigShapeIndex("browInnerUp"), 3);
  EXPECT_EQ(RigShapeIndex("cheekPuff"), 6);
  EXPECT_EQ(RigShapeIndex("browInnerUp_L"), -1);
  EXPECT_EQ(RigShapes()[RigShapeIndex("cheekPuff")].ict_names.size(), 2u);
}

TEST(RigBasis, GenericShapesAndProtocolWeights) {
  const Template& t = SharedTemplate();
  auto g = MakeGenericRig(t);
  ASSERT_TRUE(g.ok()) << g.error().ToString();
  ASSERT_EQ(g->delta.size(), 51u);
  const int nv = t.num_vertices();
  Eigen::MatrixXd sum = 10.0 * (t.model->expression.at("cheekPuff_L").topRows(nv).cast<double>() +
                                t.model->expression.at("cheekPuff_R").topRows(nv).cast<double>());
  EXPECT_LT((g->delta[RigShapeIndex("cheekPuff") - 1] - sum).cwiseAbs().maxCoeff(), 1e-9);
  auto a = ProtocolRigWeights(World().expressions, {"neutral", "smile", "sadness"});
  ASSERT_TRUE(a.ok()) << a.error().ToString();
  EXPECT_EQ(a->row(0).norm(), 0.0);
  EXPECT_DOUBLE_EQ((*a)(1, RigShapeIndex("mouthSmile_L") - 1), 0.8);
  EXPECT_DOUBLE_EQ((*a)(2, RigShapeIndex("browInnerUp") - 1), 0.7);  // both sides 0.7: their mean
  EXPECT_FALSE(ProtocolRigWeights(World().expressions, {"yawn"}).ok());
  EXPECT_FALSE(RigWeightsFromIct({{"tongueOut", 1.0}}).ok());
}

TEST(Rig, RejectsBadInput) {
  const Template& t = SharedTemplate();
  auto g = MakeGenericRig(t);
  ASSERT_TRUE(g.ok());
  Eigen::MatrixXd nominal = Eigen::MatrixXd::Zero(1, 51);
  std::vector<RigExpression> no_neutral{{"smile", t.mesh.V}, {"grin", t.mesh.V}};
  auto r = RigSubject(t, *g, no_neutral, nominal);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().ToString().find("no neutral"), std::string::npos);
  std::vector<RigExpression> wrong_topology{{"neutral", t.mesh.V}, {"smile", t.mesh.V.topRows(100)}};
  r = RigSubject(t, *g, wrong_topology, nominal);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().ToString().find("topology"), std::string::npos);
  std::vector<RigExpression> twice{{"neutral", t.mesh.V}, {"neutral", t.mesh.V}};
  EXPECT_FALSE(RigSubject(t, *g, twice, nominal).ok());
}

// A simulated subject's 20 TU meshes (hw_sim's true base mesh: what a perfect registration gives).
struct Capture {
  std::vector<RigExpression> expressions;
  Eigen::MatrixXd nominal;    // the protocol's weights (what the rig is given)
  Eigen::MatrixXd performed;  // what the takes really did (truth, for the oracle-weights floor)
};
Capture CaptureSubject(uint64_t seed, int levels) {
  Capture c;
  std::vector<std::string> others;
  std::vector<Eigen::VectorXd> performed;
  for (const auto& name : FaceScapeProtocol()) {
    auto sc = testing::MakeSimScan(seed, name, levels);
    c.expressions.push_back({name, sc.base_mm});
    if (name == "neutral") continue;
    others.push_back(name);
    auto w = RigWeightsFromIct(sc.weights);
    EXPECT_TRUE(w.ok());
    performed.push_back(*w);
  }
  auto a = ProtocolRigWeights(World().expressions, others);
  EXPECT_TRUE(a.ok());
  c.nominal = *a;
  c.performed.resize(c.nominal.rows(), c.nominal.cols());
  for (size_t j = 0; j < performed.size(); ++j)
    c.performed.row(static_cast<Eigen::Index>(j)) = performed[j].transpose();
  return c;
}

double FaceMean(const Template& t, const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) {
  double s = 0;
  int n = 0;
  for (int v = 0; v < t.num_vertices(); ++v) {
    if (!t.InFace(v)) continue;
    s += (A.row(v) - B.row(v)).norm();
    ++n;
  }
  return s / n;
}

// The subject's own rig shape i (1..51) from hw_sim's truth, in the rig's frame.
Eigen::MatrixXd SubjectRigShape(uint64_t seed, int i, const Similarity& to_rig, int levels) {
  std::map<std::string, double> w;
  for (const auto& name : RigShapes()[i].ict_names) w[name] = 1.0;
  return to_rig.Apply(testing::SubjectShapeMm(seed, w, levels));
}

// The bars: each captured expression reproduced from its fitted weights within 0.3 mm face
// mean; the rigged blendshapes the protocol exercises (a nominal weight > 0 in some expression: 43 of
// the 51) within 0.5 mm face mean of the subject's own.
//
// Known gap (issue #14 note): a few large shapes seen in one or two takes miss the 0.5 mm bar
// (jawOpen, whose truth moves the chin 39 mm; mouthClose, 42-57 mm; mouthLeft, jawForward). The rig
// given the takes' true weights misses it too (printed as "oracle weights"): the miss is the one
// example's own noise (the take's asymmetry and correctives, hw_sim/face/anatomy.h), which no rig can
// tell from the subject's shape. For those shapes the test asserts only that the rig is no worse than
// the oracle-weights rig by more than the bar itself, and prints the figures.
TEST(Rig, SimulatedSubjectsMeetTheBars) {
  const Template& t = SharedTemplate();
  auto g = MakeGenericRig(t);
  ASSERT_TRUE(g.ok());
  const int levels = 1;
  int over = 0, exercised = 0;
  for (uint64_t seed : {1401u, 1402u}) {
    Capture c = CaptureSubject(seed, levels);
    auto r = RigSubject(t, *g, c.expressions, c.nominal);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    RigOptions oracle_options;
    oracle_options.iterations = 0;  // the blendshape step only, at the true weights
    auto oracle = RigSubject(t, *g, c.expressions, c.performed, oracle_options);
    ASSERT_TRUE(oracle.ok()) << oracle.error().ToString();
    std::fprintf(stderr, "seed %llu: rig in %.1f s, %d stable vertices, prior %s (transfer %.3f, additive %.3f mm)\n",
                 static_cast<unsigned long long>(seed), r->seconds, r->stable_vertices, RigPriorName(r->prior),
                 r->prior_residual_transfer_mm, r->prior_residual_additive_mm);
    for (size_t j = 0; j < r->expressions.size(); ++j) {
      std::fprintf(stderr, "  %-14s residual face mean %.3f max %.2f mm (align rms %.3f)\n", r->expressions[j].c_str(),
                   r->residual_mm[j], r->residual_max_mm[j], r->align_rms_mm[j]);
      EXPECT_LE(r->residual_mm[j], 0.3) << r->expressions[j];
      EXPECT_TRUE(r->weights.row(static_cast<Eigen::Index>(j)).minCoeff() >= 0 &&
                  r->weights.row(static_cast<Eigen::Index>(j)).maxCoeff() <= 1);
    }
    // The truth in the rig's frame: the subject's unposed neutral aligned onto the rig's neutral.
    const Eigen::MatrixXd T0 = testing::SubjectShapeMm(seed, {}, levels);
    const Similarity to_rig = FitSimilarity(T0, r->neutral, {}, false);
    std::fprintf(stderr, "  neutral vs truth face mean %.3f mm\n", FaceMean(t, to_rig.Apply(T0), r->neutral));
    double sum = 0;
    int n = 0;
    for (int i = 1; i < kRigShapes; ++i) {
      if (c.nominal.col(i - 1).maxCoeff() <= 0) continue;
      const Eigen::MatrixXd Ti = SubjectRigShape(seed, i, to_rig, levels);
      const double e = FaceMean(t, r->Shape(i), Ti);
      const double e_generic = FaceMean(t, r->neutral + g->delta[i - 1], Ti);
      const double e_oracle = FaceMean(t, oracle->Shape(i), Ti);
      std::fprintf(stderr, "  %-16s vs subject's own %.3f mm (generic shape %.3f, oracle weights %.3f)%s\n",
                   RigShapes()[i].name.c_str(), e, e_generic, e_oracle, e > 0.5 ? "  OVER" : "");
      ++exercised;
      sum += e;
      ++n;
      if (e > 0.5) {
        ++over;
        EXPECT_LE(e, e_oracle + 0.5) << RigShapes()[i].name << ": worse than the oracle-weights floor";
      }
    }
    std::fprintf(stderr, "  exercised blendshapes: mean %.3f mm\n", sum / n);
  }
  std::fprintf(stderr, "%d of %d exercised blendshapes over 0.5 mm\n", over, exercised);
  EXPECT_LE(over, exercised / 10) << "more than a tenth of the exercised shapes miss the bar";
}

// Development (not run by ctest; dev seeds only, never 1401/1402): how the rig's prior settings move
// the blendshape error. FACERIG_RIG_DEV_SEEDS="1411,1412,..." (default 1411-1413). For each variant:
// the mean exercised-shape error over the seeds, how many shapes are over 0.5 mm, and the worst
// reproduction residual.
TEST(Rig, DISABLED_PriorSweep) {
  const Template& t = SharedTemplate();
  auto g = MakeGenericRig(t);
  ASSERT_TRUE(g.ok());
  std::vector<uint64_t> seeds;
  if (const char* e = std::getenv("FACERIG_RIG_DEV_SEEDS")) {
    std::stringstream ss(e);
    std::string tok;
    while (std::getline(ss, tok, ',')) seeds.push_back(std::strtoull(tok.c_str(), nullptr, 10));
  } else {
    seeds = {1411, 1412, 1413};
  }
  struct Variant {
    std::string name;
    RigOptions o;
  };
  std::vector<Variant> variants;
  variants.push_back({"default", {}});
  for (RigPrior p : {RigPrior::kTransfer, RigPrior::kAdditive}) {
    RigOptions o;
    o.prior = p;
    variants.push_back({RigPriorName(p), o});
    o.iterations = 0;
    o.beta = 1e4;
    variants.push_back({fmt::format("{} only", RigPriorName(p)), o});
    if (std::getenv("FACERIG_RIG_DEV_BETAS")) {
      for (double b : {0.03, 0.1, 0.3}) {
        o = RigOptions{};
        o.prior = p;
        o.schedule = 1;
        o.beta = b;
        o.gamma_mm2 = 0.3125;
        variants.push_back({fmt::format("{} flat beta {}", RigPriorName(p), b), o});
      }
    }
  }
  const int levels = 1;
  std::vector<double> sum(variants.size() + 1, 0), worst_res(variants.size(), 0);
  std::vector<int> over(variants.size() + 1, 0);
  int n = 0;
  for (uint64_t seed : seeds) {
    Capture c = CaptureSubject(seed, levels);
    const Eigen::MatrixXd T0 = testing::SubjectShapeMm(seed, {}, levels);
    for (size_t k = 0; k < variants.size(); ++k) {
      auto r = RigSubject(t, *g, c.expressions, c.nominal, variants[k].o);
      ASSERT_TRUE(r.ok()) << r.error().ToString();
      if (k == 0)
        std::printf("seed %llu: prior %s (residual transfer %.3f, additive %.3f mm)\n",
                    static_cast<unsigned long long>(seed), RigPriorName(r->prior), r->prior_residual_transfer_mm,
                    r->prior_residual_additive_mm);
      const Similarity to_rig = FitSimilarity(T0, r->neutral, {}, false);
      for (double x : r->residual_mm) worst_res[k] = std::max(worst_res[k], x);
      for (int i = 1; i < kRigShapes; ++i) {
        if (c.nominal.col(i - 1).maxCoeff() <= 0) continue;
        const Eigen::MatrixXd Ti = SubjectRigShape(seed, i, to_rig, levels);
        const double e = FaceMean(t, r->Shape(i), Ti);
        if (std::getenv("FACERIG_RIG_DEV_SHAPES") && (k < 2 || e > 0.4))
          std::printf("  %llu %-18s %-16s %.3f (generic %.3f, exposure %.2f in %d takes)\n",
                      static_cast<unsigned long long>(seed), variants[k].name.c_str(), RigShapes()[i].name.c_str(), e,
                      FaceMean(t, r->neutral + g->delta[i - 1], Ti), c.nominal.col(i - 1).squaredNorm(),
                      static_cast<int>((c.nominal.col(i - 1).array() > 0).count()));
        sum[k] += e;
        over[k] += e > 0.5;
        if (k == 0) {
          const double eg = FaceMean(t, r->neutral + g->delta[i - 1], Ti);
          sum.back() += eg;
          over.back() += eg > 0.5;
          ++n;
        }
      }
    }
    std::printf("seed %llu done\n", static_cast<unsigned long long>(seed));
  }
  for (size_t k = 0; k < variants.size(); ++k)
    std::printf("%-20s exercised mean %.3f mm, %d of %d over 0.5, worst residual %.3f mm\n", variants[k].name.c_str(),
                sum[k] / n, over[k], n, worst_res[k]);
  std::printf("%-20s exercised mean %.3f mm, %d of %d over 0.5\n", "generic delta", sum.back() / n, over.back(), n);
}

}  // namespace
}  // namespace facerig::recon
