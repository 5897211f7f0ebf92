#include "recon/template/template.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "recon/geom/observability.h"
#include "recon/geom/topology.h"

namespace facerig::recon {
namespace {

TEST(Template, SkinOfIctInMillimetres) {
  auto t = LoadTemplate();
  ASSERT_TRUE(t.ok()) << t.error().ToString();
  EXPECT_EQ(t->num_vertices(), 11248);
  EXPECT_TRUE(t->mesh.has_uv());
  EXPECT_EQ(t->landmarks.size(), 68u);
  // A head is about 250 mm wide (README: ~25 cm).
  double width = t->mesh.V.col(0).maxCoeff() - t->mesh.V.col(0).minCoeff();
  EXPECT_GT(width, 180);
  EXPECT_LT(width, 320);
  // Nose tip (landmark 30) is in front of the outer eye corners (36, 45): +z out of the face.
  Eigen::MatrixXd L = t->LandmarkPositions(t->mesh.V);
  EXPECT_GT(L(30, 2), L(36, 2) + 10);
  EXPECT_GT(L(30, 2), L(45, 2) + 10);
  for (int v : t->landmarks) EXPECT_TRUE(t->InFace(v)) << v;
  // Only the skin: every triangle's vertices are in 0..11247, and there are boundaries (mouth, eyes, neck).
  EXPECT_LE(t->mesh.F.maxCoeff(), 11247);
  auto b = BoundaryVertices(t->num_vertices(), t->mesh.F);
  EXPECT_GT(std::count(b.begin(), b.end(), 1), 50);
  EXPECT_EQ(t->region[0], Region::kNarrowFace);
  EXPECT_EQ(t->region[9000], Region::kFace);
  EXPECT_EQ(t->region[11000], Region::kHeadNeck);
  // Distances to the face: 0 on it; on the head and neck the true nearest face vertex's distance (a
  // few checked by brute force), some within the model fit's 30 mm band, the back of the head far.
  ASSERT_EQ(t->face_distance_mm.size(), 11248u);
  EXPECT_EQ(t->face_distance_mm[100], 0.0);
  int band = 0;
  for (int v = 0; v < t->num_vertices(); ++v) {
    if (!t->InFace(v)) {
      EXPECT_GT(t->face_distance_mm[v], 0.0) << v;
      band += t->face_distance_mm[v] <= 30;
    }
  }
  EXPECT_GT(band, 100);
  EXPECT_GT(*std::max_element(t->face_distance_mm.begin(), t->face_distance_mm.end()), 100);
  for (int v : {9409, 10000, 11000, 11247}) {
    double best = 1e9;
    for (int j = 0; j < t->num_vertices(); ++j) {
      if (t->InFace(j)) best = std::min(best, (t->mesh.V.row(v) - t->mesh.V.row(j)).norm());
    }
    EXPECT_NEAR(t->face_distance_mm[v], best, 1e-9) << v;
  }
}

TEST(Template, PosedMovesTheJaw) {
  auto t = LoadTemplate();
  ASSERT_TRUE(t.ok());
  auto open = t->Posed({{"jawOpen", 1.0}});
  ASSERT_TRUE(open.ok()) << open.error().ToString();
  // The chin (landmark 8) drops by centimetres; the top of the head stays.
  EXPECT_LT((*open)(t->landmarks[8], 1), t->mesh.V(t->landmarks[8], 1) - 10);
  EXPECT_FALSE(t->Posed({{"noSuchShape", 1.0}}).ok());
}

TEST(Template, MissingFolderIsAClearError) {
  TemplateOptions o;
  o.ict_dir = "/nonexistent/ict";
  auto t = LoadTemplate(o);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.error().message.find("/nonexistent/ict"), std::string::npos);
}

// What no frontal camera sees on the template (recon/geom/observability.h): the junction of the closed
// lips (the inner lip corners 60 and 64 sit in it) and the nostrils' interior, while every other
// landmark, on open skin, is seen.
TEST(Template, FrontalCamerasMissTheLipJunctionAndTheNostrils) {
  TemplateOptions to;
  to.expressions = false;
  to.identities = 0;
  auto t = LoadTemplate(to);
  ASSERT_TRUE(t.ok()) << t.error().ToString();
  auto seen = ObservedVertices(t->mesh.V, t->mesh.F, FrontalViewpoints(), {}, t->face_vertices);
  ASSERT_TRUE(seen.ok()) << seen.error().ToString();
  for (int l = 0; l < 68; ++l) {
    EXPECT_EQ((*seen)[t->landmarks[l]], l != 60 && l != 64) << "landmark " << l;
  }
  const Eigen::RowVector3d sub = t->mesh.V.row(t->landmarks[33]);  // under the nose
  const Eigen::RowVector3d lips = 0.5 * (t->mesh.V.row(t->landmarks[62]) + t->mesh.V.row(t->landmarks[66]));
  int hidden = 0, nose = 0, mouth = 0, nose_all = 0, mouth_all = 0;
  for (int i : t->face_vertices) {
    const bool h = !(*seen)[i];
    const double dn = (t->mesh.V.row(i) - sub).norm(), dm = (t->mesh.V.row(i) - lips).norm();
    hidden += h;
    if (dn < 20) {
      nose += h;
      ++nose_all;
    }
    if (dm < 25) {
      mouth += h;
      ++mouth_all;
    }
  }
  // The nostrils' interior and the lip junction hold hundreds of the template's vertices (1,133 of the
  // 9,409 face vertices are hidden: 176 within 20 mm under the nose, 517 within 25 mm of the lips'
  // centre, most of the rest in the ears' folds and the eyes' corners); most of the face is open skin.
  EXPECT_GE(nose, 100);
  EXPECT_GE(mouth, 300);
  EXPECT_LE(hidden, 0.15 * t->face_vertices.size());
  EXPECT_LT(nose, nose_all / 2);
  EXPECT_LT(mouth, mouth_all / 2);
}

}  // namespace
}  // namespace facerig::recon
