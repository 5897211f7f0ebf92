#include "recon/transfer/deformation_transfer.h"

#include <gtest/gtest.h>

#include "recon/template/template.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {

double MeanFaceError(const Template& t, const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) {
  double e = 0;
  int c = 0;
  for (int i = 0; i < t.num_vertices(); ++i) {
    if (t.InFace(i)) {
      e += (A.row(i) - B.row(i)).norm();
      ++c;
    }
  }
  return e / c;
}

// ICT's blendshape deltas do not depend on identity, so the subject's neutral plus the same deltas is
// the exact answer for a transferred expression. That answer exists only for a subject inside the
// model, in the template's frame: the in-span generator (a test of the transfer's machinery).
TEST(DeformationTransfer, CarriesTemplateExpressionsOntoASubject) {
  TemplateOptions to;
  to.identities = 0;
  auto t = LoadTemplate(to);
  ASSERT_TRUE(t.ok()) << t.error().ToString();
  auto s = testing::MakeSimScan(21, "neutral", 0, 0, sim::RealismOptions::InSpan());
  auto dt = DeformationTransfer::Create(t->mesh.V, s.base_mm, t->mesh.F);
  ASSERT_TRUE(dt.ok()) << dt.error().ToString();
  // No deformation in, none out.
  auto same = dt->Transfer(t->mesh.V);
  ASSERT_TRUE(same.ok());
  EXPECT_LT(MeanFaceError(*t, *same, s.base_mm), 1e-6);
  for (const char* name : {"mouth_stretch", "smile", "jaw_left", "brow_raiser", "lip_funneler"}) {
    const auto* def = sim::FindExpression(testing::World().expressions, name);
    ASSERT_NE(def, nullptr) << name;
    auto posed = t->Posed(def->weights);
    ASSERT_TRUE(posed.ok());
    auto truth_delta = t->Posed(def->weights);
    Eigen::MatrixXd truth = s.base_mm + (*truth_delta - t->mesh.V);
    auto out = dt->Transfer(*posed);
    ASSERT_TRUE(out.ok()) << out.error().ToString();
    double moved = MeanFaceError(*t, s.base_mm, truth), err = MeanFaceError(*t, *out, truth);
    std::printf("%s: expression moves the face %.3f mm on average; transfer error %.3f mm\n", name, moved, err);
    EXPECT_LT(err, 0.25 * moved) << name;
    EXPECT_LT(err, 0.5) << name;
  }
}

TEST(DeformationTransfer, BadInputs) {
  Eigen::MatrixXd V(3, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  EXPECT_FALSE(DeformationTransfer::Create(V, V.topRows(2), F).ok());
  Eigen::MatrixXi bad(1, 3);
  bad << 0, 1, 5;
  EXPECT_FALSE(DeformationTransfer::Create(V, V, bad).ok());
  auto dt = DeformationTransfer::Create(V, V, F);
  ASSERT_TRUE(dt.ok());
  Eigen::MatrixXd nan = V;
  nan(0, 0) = std::nan("");
  EXPECT_FALSE(dt->Transfer(nan).ok());
}

}  // namespace
}  // namespace facerig::recon
