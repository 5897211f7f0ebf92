#include "recon/geom/observability.h"

#include <gtest/gtest.h>

#include <cmath>

namespace facerig::recon {
namespace {

// A square grid of (k + 1)^2 vertices, `size_mm` wide, centred at (0, 0, z), facing +z (or -z).
void AddGrid(int k, double size_mm, double z, bool up, Eigen::MatrixXd* V, Eigen::MatrixXi* F) {
  const int base = static_cast<int>(V->rows()), nv = (k + 1) * (k + 1);
  V->conservativeResize(base + nv, 3);
  for (int y = 0; y <= k; ++y)
    for (int x = 0; x <= k; ++x)
      V->row(base + y * (k + 1) + x) << size_mm * (x / double(k) - 0.5), size_mm * (y / double(k) - 0.5), z;
  const int f0 = static_cast<int>(F->rows());
  F->conservativeResize(f0 + 2 * k * k, 3);
  int f = f0;
  for (int y = 0; y < k; ++y)
    for (int x = 0; x < k; ++x) {
      const int a = base + y * (k + 1) + x, b = a + 1, c = a + k + 1, d = c + 1;
      if (up) {
        F->row(f++) << a, b, d;
        F->row(f++) << a, d, c;
      } else {
        F->row(f++) << a, d, b;
        F->row(f++) << a, c, d;
      }
    }
}

TEST(Observability, AShelfHidesWhatIsUnderIt) {
  // A 10 mm patch at z = 0 under a 100 mm shelf at z = 5, both facing +z, seen from the generic
  // frontal viewpoints (they look along +z): the shelf hides the patch from every direction within
  // 75 degrees of its normal (at 75 degrees a ray from the patch leaves the shelf's shadow 5 tan 75 =
  // 18.7 mm out, inside the shelf's 50 mm half-width), so the patch is unobserved, the shelf observed.
  Eigen::MatrixXd V(0, 3);
  Eigen::MatrixXi F(0, 3);
  AddGrid(4, 10, 0, true, &V, &F);
  const int patch = static_cast<int>(V.rows());
  AddGrid(10, 100, 5, true, &V, &F);
  auto seen = ObservedVertices(V, F, FrontalViewpoints(), {});
  ASSERT_TRUE(seen.ok()) << seen.error().ToString();
  for (int i = 0; i < V.rows(); ++i) EXPECT_EQ((*seen)[i], i >= patch) << i;
  // Without the shelf the patch is seen; turned away (facing -z) nothing is.
  Eigen::MatrixXd V2(0, 3);
  Eigen::MatrixXi F2(0, 3);
  AddGrid(4, 10, 0, false, &V2, &F2);
  seen = ObservedVertices(V2, F2, FrontalViewpoints(), {});
  ASSERT_TRUE(seen.ok());
  for (char s : *seen) EXPECT_EQ(s, 0);
  AddGrid(4, 10, 0, true, &V, &F);  // not needed below; the shelf case again with camera centres:
  Viewpoints cams;
  cams.centres_mm = {{0, 0, 1000}, {300, 0, 1000}};  // above the shelf: they see it, not the patch
  seen = ObservedVertices(V, F, cams, {});
  ASSERT_TRUE(seen.ok());
  for (int i = 0; i < patch; ++i) EXPECT_EQ((*seen)[i], 0) << i;
  EXPECT_EQ((*seen)[patch + 60], 1);
  // min_views 0 is off; fewer viewpoints than min_views is an error naming the count.
  ObservabilityOptions off;
  off.min_views = 0;
  seen = ObservedVertices(V, F, cams, off);
  ASSERT_TRUE(seen.ok());
  for (char s : *seen) EXPECT_EQ(s, 1);
  ObservabilityOptions three;
  three.min_views = 3;
  EXPECT_FALSE(ObservedVertices(V, F, cams, three).ok());
}

}  // namespace
}  // namespace facerig::recon
