#include "recon/report/overlay.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "recon/testing/skin_template.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() { return testing::SkinTemplate(); }

struct Counts {
  int scan = 0, colour = 0, grey_edge = 0;
};

// Pixels of the first (front) view: the scan's shading (grey, not the background), and edge pixels
// of exactly `colour`.
Counts Count(const RgbImage& img, int view_size, std::array<uint8_t, 3> colour) {
  Counts c;
  for (int y = 0; y < view_size; ++y) {
    for (int x = 0; x < view_size; ++x) {
      const uint8_t* p = img.at(x, y);
      if (p[0] == colour[0] && p[1] == colour[1] && p[2] == colour[2])
        ++c.colour;
      else if (p[0] == p[1] && p[1] == p[2] && p[0] == 128)
        ++c.grey_edge;
      else if (p[0] == p[1] && p[1] == p[2] && p[0] > 30)
        ++c.scan;
    }
  }
  return c;
}

Mesh Moved(const Mesh& m, const Eigen::Matrix3d& R, const Eigen::RowVector3d& t) {
  Mesh out = m;
  out.V = (m.V * R.transpose()).rowwise() + t;
  return out;
}

TEST(Overlay, DrawsTheTuEdgesWhereTheyAreNotHiddenByTheScan) {
  const Mesh& T = Tmpl().mesh;
  const SurfaceIndex scan(T.V, T.F);
  OverlayOptions o;
  o.view_size = 800;
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(T.V.rows());
  const auto blue = ResidualColour(0);
  auto on = RenderOverlay(Tmpl(), T, zero, scan, o);
  ASSERT_TRUE(on.ok()) << on.error().ToString();
  EXPECT_EQ(on->width, 2 * o.view_size);
  EXPECT_EQ(on->height, o.view_size + 64);  // the colour bar below
  const Counts c_on = Count(*on, o.view_size, blue);
  EXPECT_GT(c_on.scan, o.view_size * o.view_size / 4);  // the face fills the view
  EXPECT_GT(c_on.colour, c_on.scan / 20);               // the wireframe is drawn ...
  EXPECT_LT(c_on.colour, c_on.scan);                    // ... as lines, not a fill
  // 3 mm behind the scan (along the face's view axis): hidden, beyond hidden_mm.
  auto behind = RenderOverlay(Tmpl(), Moved(T, Eigen::Matrix3d::Identity(), {0, 0, -3}), zero, scan, o);
  ASSERT_TRUE(behind.ok());
  EXPECT_LT(Count(*behind, o.view_size, blue).colour, c_on.colour / 20);
  // 3 mm in front: drawn.
  auto front = RenderOverlay(Tmpl(), Moved(T, Eigen::Matrix3d::Identity(), {0, 0, 3}), zero, scan, o);
  ASSERT_TRUE(front.ok());
  EXPECT_GT(Count(*front, o.view_size, blue).colour, c_on.colour / 2);
}

TEST(Overlay, EdgeColoursFollowTheResidual) {
  const Mesh& T = Tmpl().mesh;
  const SurfaceIndex scan(T.V, T.F);
  OverlayOptions o;
  o.view_size = 800;
  const Eigen::VectorXd at_max = Eigen::VectorXd::Constant(T.V.rows(), o.residual_max_mm);
  auto img = RenderOverlay(Tmpl(), T, at_max, scan, o);
  ASSERT_TRUE(img.ok());
  const Counts red = Count(*img, o.view_size, ResidualColour(1));
  EXPECT_GT(red.colour, red.scan / 20);
  EXPECT_EQ(Count(*img, o.view_size, ResidualColour(0)).colour, 0);
  const Eigen::VectorXd unmatched = Eigen::VectorXd::Constant(T.V.rows(), -1);
  auto grey = RenderOverlay(Tmpl(), T, unmatched, scan, o);
  ASSERT_TRUE(grey.ok());
  EXPECT_GT(Count(*grey, o.view_size, ResidualColour(1)).grey_edge, red.colour / 2);
}

// A scan in another pose is still seen from the face's front: the views follow the TU mesh.
TEST(Overlay, ViewsFollowTheFacesPose) {
  const Mesh& T = Tmpl().mesh;
  OverlayOptions o;
  o.view_size = 800;
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(T.V.rows());
  const SurfaceIndex scan(T.V, T.F);
  auto straight = RenderOverlay(Tmpl(), T, zero, scan, o);
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(1.2, Eigen::Vector3d(0.3, 1, 0.2).normalized())).toRotationMatrix();
  const Mesh posed = Moved(T, R, {40, -500, 1200});
  const SurfaceIndex posed_scan(posed.V, posed.F);
  auto turned = RenderOverlay(Tmpl(), posed, zero, posed_scan, o);
  ASSERT_TRUE(straight.ok() && turned.ok());
  const auto blue = ResidualColour(0);
  const Counts a = Count(*straight, o.view_size, blue), b = Count(*turned, o.view_size, blue);
  EXPECT_NEAR(b.scan, a.scan, 0.02 * a.scan);
  EXPECT_NEAR(b.colour, a.colour, 0.05 * a.colour);
}

TEST(Overlay, ColourBarRunsFromBlueToRed) {
  RgbImage img;
  img.width = 600;
  img.height = 10;
  img.rgb.assign(600 * 10 * 3, 0);
  AppendColourBar(&img, 0.5, "residual (mm)", "unmatched");
  EXPECT_EQ(img.height, 74);
  const uint8_t* left = img.at(16, 10 + 32);
  const uint8_t* right = img.at(16 + 399, 10 + 32);
  EXPECT_EQ(left[2], 255);
  EXPECT_EQ(left[0], 0);
  EXPECT_EQ(right[0], 255);
  EXPECT_EQ(right[2], 0);
}

TEST(Overlay, BadInputIsAnError) {
  const Mesh& T = Tmpl().mesh;
  const SurfaceIndex scan(T.V, T.F);
  EXPECT_FALSE(RenderOverlay(Tmpl(), T, Eigen::VectorXd::Zero(3), scan).ok());
  OverlayOptions o;
  o.view_size = 10;
  EXPECT_FALSE(RenderOverlay(Tmpl(), T, Eigen::VectorXd::Zero(T.V.rows()), scan, o).ok());
  Mesh small = T;
  small.V.conservativeResize(100, 3);
  EXPECT_FALSE(RenderOverlay(Tmpl(), small, Eigen::VectorXd::Zero(100), scan).ok());
}

}  // namespace
}  // namespace facerig::recon
