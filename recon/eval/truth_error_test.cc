#include "recon/eval/truth_error.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>

#include "common/camera/rig_io.h"
#include "recon/eval/scan_error.h"
#include "recon/geom/subdivide.h"
#include "recon/geom/topology.h"
#include "recon/mesh/mesh.h"
#include "recon/testing/skin_template.h"

namespace facerig::recon {
namespace {

const Template& Tmpl() { return testing::SkinTemplate(); }

TEST(TruthError, KnownOffsets) {
  const Template& t = Tmpl();
  // The truth holds more vertices than the template (hw_sim writes the whole ICT mesh).
  Eigen::MatrixXd truth(t.num_vertices() + 10, 3);
  truth.topRows(t.num_vertices()) = t.mesh.V;
  truth.bottomRows(10).setZero();
  Eigen::MatrixXd tu = t.mesh.V;
  // Every vertex 0.3 mm off along x; the head and neck 5 mm more (outside the face region).
  tu.col(0).array() += 0.3;
  for (int i = 0; i < t.num_vertices(); ++i) {
    if (!t.InFace(i)) tu(i, 0) += 5;
  }
  // Landmark 64 (inner lip corner) 2.4 mm more along z.
  tu(t.landmarks[64], 2) += 2.4;
  auto e = CompareToTruth(t, tu, truth);
  ASSERT_TRUE(e.ok()) << e.error().ToString();
  int nface = 0;
  for (int i = 0; i < t.num_vertices(); ++i) nface += t.InFace(i);
  const double lm_err = std::hypot(0.3, 2.4);
  EXPECT_NEAR(e->face_mean_mm, 0.3 + (lm_err - 0.3) / nface, 1e-9);
  EXPECT_NEAR(e->face_p95_mm, 0.3, 1e-9);
  EXPECT_NEAR(e->face_max_mm, lm_err, 1e-9);
  EXPECT_EQ(e->worst_landmark, 64);
  EXPECT_NEAR(e->landmark_max_mm(), lm_err, 1e-9);
  EXPECT_NEAR(e->landmark_mm(30), 0.3, 1e-9);
  TruthBars bars;
  EXPECT_EQ(e->LandmarksOver(bars), std::vector<int>{64});
  EXPECT_FALSE(e->Within(bars));
  bars.landmark_mm = 2.5;
  EXPECT_TRUE(e->Within(bars));
  bars.face_mean_mm = 0.25;
  EXPECT_FALSE(e->Within(bars));
  const auto j = e->ToJson(TruthBars{});
  EXPECT_EQ(j["landmark_mm"].size(), 68u);
  EXPECT_EQ(j["landmarks_over_bar"], nlohmann::json::array({64}));
  EXPECT_FALSE(j["within_bars"].get<bool>());
}

// A TU mesh that is the truth moved rigidly (1 deg about an axis 100 mm off, 2 mm along y): the face
// mean is the motion's, the rigidly aligned one nothing.
TEST(TruthError, RigidlyAlignedMeanTakesOutTheFrame) {
  const Template& t = Tmpl();
  const Eigen::MatrixXd truth = t.mesh.V;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(M_PI / 180, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
  const Eigen::RowVector3d pivot(100, 0, 0), shift(0, 2, 0);
  Eigen::MatrixXd tu = ((truth.rowwise() - pivot) * R.transpose()).rowwise() + (pivot + shift);
  auto e = CompareToTruth(t, tu, truth);
  ASSERT_TRUE(e.ok()) << e.error().ToString();
  EXPECT_GT(e->face_mean_mm, 1.0);
  EXPECT_LT(e->face_mean_rigid_mm, 1e-6);
  EXPECT_EQ(e->ToJson(TruthBars{})["face_mean_rigid_mm"].get<double>(), e->face_mean_rigid_mm);
}

TEST(TruthError, BadInputs) {
  const Template& t = Tmpl();
  Eigen::MatrixXd tu = t.mesh.V;
  EXPECT_EQ(CompareToTruth(t, tu.topRows(100), tu).error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(CompareToTruth(t, tu, tu.topRows(100)).error().code, ErrorCode::kInvalidArgument);
  tu(5, 1) = std::nan("");
  EXPECT_EQ(CompareToTruth(t, tu, t.mesh.V).error().code, ErrorCode::kInvalidArgument);
  EXPECT_FALSE((TruthBars{0, 2}.Check().ok()));
  EXPECT_TRUE(TruthBars{}.Check().ok());
}

// A truth folder as hw_sim writes it (mesh_base.obj, mesh_dense.ply, params.json) for the template's own
// surface, seen by three frontal cameras 600 mm in front; the scan is the dense truth moved along its
// normals. Accuracy is the offset, completeness counts it within 2 footprints, the footprint is the
// cameras' distance to the face's centroid over fx.
TEST(ScanError, TruthFolderScoresAKnownOffset) {
  const Template& t = Tmpl();
  const auto dir = std::filesystem::temp_directory_path() / ("facerig_scan_error_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const Mesh base{t.mesh.V, t.mesh.F, {}, {}};
  const Mesh dense = SubdivideMidpoint(base, 1);
  ASSERT_TRUE(WriteMesh(dir / "mesh_base.obj", base).ok());
  ASSERT_TRUE(WriteMesh(dir / "mesh_dense.ply", dense).ok());
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  int nf = 0;
  for (int i = 0; i < t.num_vertices(); ++i) {
    if (t.InFace(i)) centroid += t.mesh.V.row(i).transpose(), ++nf;
  }
  centroid /= nf;
  std::vector<RigCamera> cams;
  double footprint = 0;
  for (int k = 0; k < 3; ++k) {
    RigCamera c;
    c.index = k;
    c.name = "F0" + std::to_string(k);
    c.serial = "0000" + std::to_string(k);
    c.width = 3000, c.height = 2000;
    c.fx = c.fy = 1500, c.cx = 1500, c.cy = 1000;
    c.R = Eigen::Vector3d(1, -1, -1).asDiagonal();  // looking down -z (the face looks along +z)
    const Eigen::Vector3d centre = centroid + Eigen::Vector3d(100.0 * (k - 1), 0, 600);
    c.t = -c.R * centre;
    cams.push_back(c);
    footprint += (centre - centroid).norm() / c.fx / 3;
  }
  ASSERT_TRUE(WriteParamsJson(dir / "params.json", cams).ok());
  const Eigen::MatrixXd N = VertexNormals(dense.V, dense.F);
  for (double offset : {0.1, 1.5}) {
    const Eigen::MatrixXd scan_V = dense.V + offset * N;
    auto r = CompareScanToTruthFolder(t, scan_V, dense.F, dir);
    ASSERT_TRUE(r.ok()) << r.error().ToString();
    EXPECT_NEAR(r->footprint_mm, footprint, 1e-6);
    EXPECT_NEAR(r->error.accuracy_median_mm, offset, 0.02 * offset + 0.005) << offset;
    std::printf("offset %.1f mm: footprint %.3f mm, accuracy median %.3f p90 %.3f, completeness %.3f\n", offset,
                r->footprint_mm, r->error.accuracy_median_mm, r->error.accuracy_p90_mm, r->error.completeness_fraction);
    if (offset < 2 * footprint) {
      EXPECT_GT(r->error.completeness_fraction, 0.99);
      EXPECT_TRUE(r->Within());
    } else {
      EXPECT_LT(r->error.completeness_fraction, 0.01);
      EXPECT_FALSE(r->Within());
      EXPECT_FALSE(r->ToJson()["within_bars"].get<bool>());
    }
  }
  EXPECT_FALSE(CompareScanToTruthFolder(t, dense.V, dense.F, dir / "missing").ok());
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace facerig::recon
