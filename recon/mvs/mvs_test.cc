// Unit tests of recon/mvs: COLMAP's map format, the sparse text model, PatchMatch on an analytic
// scene (a textured sphere seen by five pinhole cameras) and the geometric filter.
#include "recon/mvs/mvs.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "common/fs/atomic_file.h"
#include "recon/mvs/colmap_format.h"
#include "recon/mvs/colmap_runner.h"
#include "recon/mvs/patch_match.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

fs::path TmpDir(const std::string& name) {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / ("mvs_test_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(ColmapMap, RoundTripsInChannelPlanarOrder) {
  FloatMap m(5, 3, 3);
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r)
      for (int x = 0; x < 5; ++x) m.at(r, x, c) = float(100 * c + 10 * r + x);
  std::string b = EncodeColmapMap(m);
  ASSERT_EQ(b.substr(0, 6), "5&3&3&");
  ASSERT_EQ(b.size(), 6 + 45 * 4u);
  // index c*W*H + row*W + col: channel 2, row 1, col 4 is float 2*15 + 1*5 + 4 = 39.
  float v;
  std::memcpy(&v, b.data() + 6 + 39 * 4, 4);
  EXPECT_EQ(v, 214.0f);
  auto back = DecodeColmapMap(b);
  ASSERT_TRUE(back.ok()) << back.error().ToString();
  EXPECT_EQ(back->data, m.data);
  EXPECT_EQ(back->channels, 3);
}

TEST(ColmapMap, CorruptFilesAreRefusedWithTheReason) {
  FloatMap m(4, 2, 1, 1.0f);
  std::string b = EncodeColmapMap(m);
  auto trunc = DecodeColmapMap(b.substr(0, b.size() - 4));
  ASSERT_FALSE(trunc.ok());
  EXPECT_EQ(trunc.error().code, ErrorCode::kCorrupt);
  EXPECT_NE(trunc.error().message.find("bytes follow"), std::string::npos);
  EXPECT_FALSE(DecodeColmapMap("4&x&1&abcd").ok());
  EXPECT_FALSE(DecodeColmapMap("4&2&2&" + std::string(64, '\0')).ok());  // 2 channels: neither depth nor normal
  std::string nan = b;
  float q = std::nanf("");
  std::memcpy(nan.data() + 6, &q, 4);
  EXPECT_FALSE(DecodeColmapMap(nan).ok());
  fs::path d = TmpDir("io");
  ASSERT_TRUE(WriteColmapMap(d / "a.bin", m).ok());
  auto r = ReadColmapMap(d / "a.bin");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->data, m.data);
  EXPECT_EQ(ReadColmapMap(d / "missing.bin").error().code, ErrorCode::kNotFound);
}

// ---- An analytic scene ------------------------------------------------------------------------------

constexpr double kRadius = 120;
const Eigen::Vector3d kCentre(0, 0, 1000);

double Lattice(int x, int y, int z) {
  uint64_t h =
      uint64_t(x) * 0x9E3779B185EBCA87ULL ^ uint64_t(y) * 0xC2B2AE3D27D4EB4FULL ^ uint64_t(z) * 0x165667B19E3779F9ULL;
  h ^= h >> 29;
  h *= 0xBF58476D1CE4E5B9ULL;
  h ^= h >> 32;
  return double(h & 0xFFFF) / 65535.0;
}
double ValueNoise(const Eigen::Vector3d& p) {
  Eigen::Vector3d f = p.array().floor();
  Eigen::Vector3d t = p - f;
  int x = int(f.x()), y = int(f.y()), z = int(f.z());
  double v = 0;
  for (int c = 0; c < 8; ++c) {
    int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
    double w = (dx ? t.x() : 1 - t.x()) * (dy ? t.y() : 1 - t.y()) * (dz ? t.z() : 1 - t.z());
    v += w * Lattice(x + dx, y + dy, z + dz);
  }
  return v;
}
// Albedo on the sphere: three octaves at 6, 3 and 1.5 mm.
double Albedo(const Eigen::Vector3d& X) {
  return 0.2 + 0.35 * ValueNoise(X / 6.0) + 0.25 * ValueNoise(X / 3.0 + Eigen::Vector3d(7, 1, 3)) +
         0.15 * ValueNoise(X / 1.5 + Eigen::Vector3d(2, 9, 5));
}

RigCamera Camera(double yaw_deg, int index) {
  RigCamera c;
  c.index = index;
  c.name = "V" + std::to_string(index);
  c.width = 320;
  c.height = 240;
  c.fx = c.fy = 1600;
  c.cx = 160;
  c.cy = 120;
  // Looks at the sphere's centre from 1000 mm, turned about the vertical axis through it.
  double a = yaw_deg * M_PI / 180.0;
  Eigen::Vector3d centre = kCentre + 1000.0 * Eigen::Vector3d(std::sin(a), 0, -std::cos(a));
  Eigen::Vector3d z = (kCentre - centre).normalized();
  Eigen::Vector3d x = Eigen::Vector3d(0, 1, 0).cross(z).normalized();
  Eigen::Vector3d y = z.cross(x);
  c.R.row(0) = x.transpose();
  c.R.row(1) = y.transpose();
  c.R.row(2) = z.transpose();
  c.t = -c.R * centre;
  return c;
}

// Camera-frame depth of the sphere at pixel (col + 0.5 + ox, row + 0.5 + oy), or 0.
double SphereDepth(const RigCamera& c, double x, double y, Eigen::Vector3d* X = nullptr) {
  Eigen::Vector3d dir_c((x - c.cx) / c.fx, (y - c.cy) / c.fy, 1.0);
  Eigen::Vector3d o = c.Center(), d = (c.R.transpose() * dir_c);
  Eigen::Vector3d oc = o - kCentre;
  double b = oc.dot(d), a = d.squaredNorm(), cc = oc.squaredNorm() - kRadius * kRadius;
  double disc = b * b - a * cc;
  if (disc < 0) return 0;
  double s = (-b - std::sqrt(disc)) / a;  // z = s since dir_c.z = 1
  if (X) *X = o + s * d;
  return s;
}

MvsView Render(const RigCamera& c) {
  MvsView v;
  v.camera = c;
  v.gray = cv::Mat(c.height, c.width, CV_32F, cv::Scalar(0.05));
  v.mask = cv::Mat(c.height, c.width, CV_8U, cv::Scalar(0));
  for (int r = 0; r < c.height; ++r)
    for (int k = 0; k < c.width; ++k) {
      double sum = 0;
      int hits = 0;
      for (int s = 0; s < 4; ++s) {  // 2 x 2 supersampling
        Eigen::Vector3d X;
        if (SphereDepth(c, k + 0.25 + 0.5 * (s & 1), r + 0.25 + 0.5 * (s >> 1), &X) > 0) {
          sum += Albedo(X);
          ++hits;
        } else {
          sum += 0.05;
        }
      }
      v.gray.at<float>(r, k) = float(sum / 4);
      if (hits == 4) v.mask.at<uint8_t>(r, k) = 255;
    }
  return v;
}

struct Scene {
  std::vector<MvsView> views;
  Scene() {
    int i = 0;
    for (double yaw : {-16.0, -8.0, 0.0, 8.0, 16.0}) views.push_back(Render(Camera(yaw, i++)));
  }
};
const Scene& TheScene() {
  static Scene s;
  return s;
}

struct DepthStats {
  double median_err = 0, p90_err = 0, coverage = 0, median_normal_deg = 0;
};
DepthStats Compare(const MvsView& v, const DepthEstimate& e) {
  std::vector<double> err, nerr;
  int wanted = 0;
  for (int r = 0; r < v.camera.height; ++r)
    for (int k = 0; k < v.camera.width; ++k) {
      if (!v.mask.at<uint8_t>(r, k)) continue;
      ++wanted;
      float d = e.depth.at(r, k);
      if (d <= 0) continue;
      Eigen::Vector3d X;
      double truth = SphereDepth(v.camera, k + 0.5, r + 0.5, &X);
      err.push_back(std::abs(d - truth));
      Eigen::Vector3d n_true = v.camera.R * (X - kCentre).normalized();
      Eigen::Vector3d n(e.normal.at(r, k, 0), e.normal.at(r, k, 1), e.normal.at(r, k, 2));
      nerr.push_back(std::acos(std::clamp(n.dot(n_true), -1.0, 1.0)) * 180 / M_PI);
    }
  DepthStats s;
  if (err.empty()) return s;
  std::sort(err.begin(), err.end());
  std::sort(nerr.begin(), nerr.end());
  s.median_err = err[err.size() / 2];
  s.p90_err = err[err.size() * 9 / 10];
  s.median_normal_deg = nerr[nerr.size() / 2];
  s.coverage = double(err.size()) / wanted;
  return s;
}

TEST(PatchMatch, RecoversAnAnalyticSphere) {
  const Scene& s = TheScene();
  PatchMatchOptions o;
  o.num_sources = 4;
  o.top_k = 2;
  o.min_angle_deg = 4;
  std::vector<RigCamera> cams;
  for (const auto& v : s.views) cams.push_back(v.camera);
  Eigen::Vector3d centre = ConvergencePoint(cams);
  EXPECT_LT((centre - kCentre).norm(), 1e-6);
  std::vector<int> src = SelectSources(cams, 2, centre, o);
  ASSERT_EQ(src.size(), 4u);
  EXPECT_TRUE((src[0] == 1 && src[1] == 3) || (src[0] == 3 && src[1] == 1));  // nearest first
  DepthEstimate e = EstimateDepth(s.views, 2, src, 1000 - 300, 1000 + 100, o);
  DepthStats st = Compare(s.views[2], e);
  // The pixel footprint at the sphere's front (880 mm, f = 1600 px) is 0.55 mm; the bars are the
  // issue's scan bars (median <= 0.5 footprint, p90 <= 2 footprints) and its completeness (95 %).
  const double footprint = 880.0 / 1600.0;
  std::printf("sphere: median %.3f mm, p90 %.3f mm, coverage %.3f, normal median %.1f deg\n", st.median_err, st.p90_err,
              st.coverage, st.median_normal_deg);
  EXPECT_LE(st.median_err, 0.5 * footprint) << st.median_err;
  EXPECT_LE(st.p90_err, 2 * footprint) << st.p90_err;
  EXPECT_GE(st.coverage, 0.95);
  EXPECT_LE(st.median_normal_deg, 10.0);
  // Deterministic whatever the thread count.
  PatchMatchOptions one = o;
  one.threads = 1;
  DepthEstimate e1 = EstimateDepth(s.views, 2, src, 1000 - 300, 1000 + 100, one);
  EXPECT_EQ(e1.depth.data, e.depth.data);
}

TEST(PatchMatch, GeometricFilterKeepsConsistentDepthsAndDropsAWrongOne) {
  const Scene& s = TheScene();
  PatchMatchOptions o;
  o.num_sources = 2;
  o.top_k = 1;
  o.min_angle_deg = 4;
  o.max_angle_deg = 10;
  // Exact depth maps from the analytic scene, one pixel of view 2 pushed 5 % off.
  std::vector<DepthEstimate> est(s.views.size());
  std::vector<std::vector<int>> sources(s.views.size());
  std::vector<RigCamera> cams;
  for (const auto& v : s.views) cams.push_back(v.camera);
  for (size_t i = 0; i < s.views.size(); ++i) {
    const RigCamera& c = s.views[i].camera;
    est[i].depth = FloatMap(c.width, c.height, 1);
    est[i].normal = FloatMap(c.width, c.height, 3);
    est[i].cost = FloatMap(c.width, c.height, 1, 0.1f);
    for (int r = 0; r < c.height; ++r)
      for (int k = 0; k < c.width; ++k) est[i].depth.at(r, k) = float(SphereDepth(c, k + 0.5, r + 0.5));
    sources[i] = SelectSources(cams, int(i), kCentre, o);
  }
  est[2].depth.at(120, 160) *= 1.05f;
  est[2].cost.at(100, 100) = 1.5f;  // over max_cost
  FilterGeometric(s.views, sources, o, &est);
  EXPECT_EQ(est[2].depth.at(120, 160), 0.0f);
  EXPECT_EQ(est[2].depth.at(100, 100), 0.0f);
  EXPECT_GT(est[2].depth.at(120, 150), 0.0f);
  EXPECT_GT(est[2].depth.at(90, 170), 0.0f);
}

TEST(PatchMatch, OptionsAreChecked) {
  PatchMatchOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.top_k = o.num_sources + 1;
  EXPECT_NE(o.Check().error().message.find("top_k"), std::string::npos);
  o = {};
  o.window_step = 9;
  EXPECT_NE(o.Check().error().message.find("window_step"), std::string::npos);
}

TEST(MvsOptions, AutoPoissonDepthMatchesTheCellToThePixelFootprint) {
  // Points filling a 200 mm cube; the PoissonRecon box is 1.1 x 200 = 220 mm. Two cameras 500 mm from
  // the centroid: with fx 1000 the footprint is 0.5 mm, so the cell must be <= 0.5 mm: 220 / 2^9 =
  // 0.43 mm (2^8 gives 0.86). With fx 250 (2 mm) 220 / 2^7 = 1.72 mm.
  std::vector<FusedPoint> pts(2);
  pts[0].X = Eigen::Vector3f(-100, -100, -100);
  pts[1].X = Eigen::Vector3f(100, 100, 100);
  RigCamera a = Camera(0, 0);
  std::vector<RigCamera> cams(2, a);
  for (auto& c : cams) {
    c.R.setIdentity();
    c.t = Eigen::Vector3d(0, 0, 500);
    c.fx = c.fy = 1000;
  }
  MvsOptions o;
  double cell = 0, fp = 0;
  EXPECT_EQ(AutoPoissonDepth(pts, cams, o, &cell, &fp), 9);
  EXPECT_NEAR(fp, 0.5, 1e-9);
  EXPECT_NEAR(cell, 220.0 / 512, 1e-9);
  for (auto& c : cams) c.fx = c.fy = 250;
  EXPECT_EQ(AutoPoissonDepth(pts, cams, o, &cell, &fp), 7);
  o.poisson_cell_px = 0.5;  // half a footprint: one level finer
  EXPECT_EQ(AutoPoissonDepth(pts, cams, o), 8);
  o.poisson_max_depth = 7;  // the range caps it
  EXPECT_EQ(AutoPoissonDepth(pts, cams, o), 7);
  o = {};
  o.poisson_depth = 4;
  EXPECT_NE(o.Check().error().message.find("poisson_depth"), std::string::npos);
  o.poisson_depth = 0;
  o.poisson_min_depth = 12;
  o.poisson_max_depth = 10;
  EXPECT_NE(o.Check().error().message.find("poisson_min_depth"), std::string::npos);
}

TEST(DenseModel, WritesTracksBothWaysAndRefusesDistortedCameras) {
  fs::path d = TmpDir("model");
  std::vector<RigCamera> cams = {Camera(-8, 0), Camera(8, 1)};
  std::vector<std::string> names = {"A.jpg", "B.jpg"};
  Track t;
  t.X = kCentre;
  t.observations = {{0, {160.5, 120.5}}, {1, {158.0, 121.0}}};
  ASSERT_TRUE(WriteDenseModel(d, cams, names, {t, t}).ok());
  auto images = ReadFile(d / "images.txt");
  ASSERT_TRUE(images.ok());
  // Image 1's 2D points in the pixel-centre-at-integer convention, each naming its 3D point.
  EXPECT_NE(images->find("160.000 120.000 1 160.000 120.000 2"), std::string::npos) << *images;
  auto pts = ReadFile(d / "points3D.txt");
  EXPECT_NE(pts->find(" 1 0 2 0\n"), std::string::npos) << *pts;
  EXPECT_NE(pts->find(" 1 1 2 1\n"), std::string::npos) << *pts;
  auto camtxt = ReadFile(d / "cameras.txt");
  EXPECT_NE(camtxt->find("1 PINHOLE 320 240 1600 1600 159.5 119.5"), std::string::npos) << *camtxt;
  cams[1].k1 = 0.01;
  EXPECT_EQ(WriteDenseModel(d, cams, names, {}).error().code, ErrorCode::kInvalidArgument);
}

TEST(ColmapRunner, MissingExecutableNamesTheOption) {
  auto r = RunColmap("/nonexistent/colmap", {"help", {}}, TmpDir("runner") / "x.log");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
  EXPECT_NE(r.error().message.find("--colmap"), std::string::npos);
  // A failing step reports its exit status and log.
  auto f = RunColmap("false", {"x", {}}, TmpDir("runner2") / "f.log");
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.error().message.find("exit status 1"), std::string::npos);
}

TEST(ColmapRunner, StepsWaitPassivelyUnlessTheEnvironmentSaysOtherwise) {
  fs::path d = TmpDir("runner_env");
  ASSERT_TRUE(AtomicWriteFile(d / "colmap", "#!/bin/sh\necho \"policy=$OMP_WAIT_POLICY\"\n").ok());
  fs::permissions(d / "colmap", fs::perms::owner_all);
  unsetenv("OMP_WAIT_POLICY");
  auto a = RunColmap((d / "colmap").string(), {"poisson_mesher", {}}, d / "a.log");
  ASSERT_TRUE(a.ok()) << a.error().ToString();
  EXPECT_EQ(*ReadFile(d / "a.log"), "policy=PASSIVE\n");
  setenv("OMP_WAIT_POLICY", "ACTIVE", 1);
  ASSERT_TRUE(RunColmap((d / "colmap").string(), {"poisson_mesher", {}}, d / "b.log").ok());
  EXPECT_EQ(*ReadFile(d / "b.log"), "policy=ACTIVE\n");
  unsetenv("OMP_WAIT_POLICY");
}

// ---- The whole pipeline on the analytic sphere, with each depth engine -------------------------------

std::vector<Photo> SpherePhotos() {
  std::vector<Photo> photos;
  for (const auto& v : TheScene().views) {
    Photo p{v.camera, v.camera.width, v.camera.height, {}};
    p.rgb.resize(size_t(p.width) * p.height * 3);
    for (int r = 0; r < p.height; ++r)
      for (int k = 0; k < p.width; ++k) {
        uint8_t g = uint8_t(std::lround(std::clamp(v.gray.at<float>(r, k), 0.0f, 1.0f) * 255.0f));
        for (int c = 0; c < 3; ++c) p.rgb[(size_t(r) * p.width + k) * 3 + c] = g;
      }
    photos.push_back(std::move(p));
  }
  return photos;
}

double MedianSphereDistance(const Mesh& scan) {
  std::vector<double> d;
  for (int i = 0; i < scan.V.rows(); ++i) d.push_back(std::abs((scan.V.row(i).transpose() - kCentre).norm() - kRadius));
  std::sort(d.begin(), d.end());
  return d.empty() ? 1e9 : d[d.size() / 2];
}

MvsOptions SphereOptions() {
  MvsOptions o;
  o.patch_match.num_sources = 4;
  o.patch_match.top_k = 2;
  o.patch_match.min_angle_deg = 4;
  o.mask_threshold = 0.1;  // the backdrop is 0.05, the sphere's albedo >= 0.2
  return o;
}

// facerig's PatchMatch (the default engine) through fusion and meshing: the scan lies on the sphere
// within half the pixel footprint (0.55 mm at its front), the accuracy bar.
TEST(RunMvs, FacerigEngineScansTheSphere) {
  const std::vector<Photo> photos = SpherePhotos();
  MvsOptions o = SphereOptions();
  Mesh scan;
  auto rep = RunMvs(photos, TmpDir("engine_facerig"), o, &scan);
  ASSERT_TRUE(rep.ok()) << rep.error().ToString();
  EXPECT_GT(rep->fused_points, 1000u);
  const double med = MedianSphereDistance(scan);
  std::printf("facerig engine: %d scan vertices, median distance to the sphere %.3f mm\n", int(scan.V.rows()), med);
  EXPECT_LE(med, 0.5 * 880.0 / 1600.0);
  EXPECT_TRUE(fs::exists(rep->workspace / "stereo/patch-match.cfg"));
}

// COLMAP's patch_match_stereo on the same kind of workspace (--depth-engine colmap): the same bar
// where COLMAP has CUDA; elsewhere the documented refusal, and the test is skipped saying so.
TEST(RunMvs, ColmapEngineScansTheSphereWhereCudaExists) {
  const std::vector<Photo> photos = SpherePhotos();
  MvsOptions o = SphereOptions();
  o.depth_engine = DepthEngine::kColmap;
  Mesh cscan;
  const fs::path cws = TmpDir("engine_colmap");
  auto crep = RunMvs(photos, cws, o, &cscan);
  if (!crep.ok()) {
    const std::string msg = crep.error().ToString();
    ASSERT_NE(msg.find("needs a COLMAP built with CUDA"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--depth-engine facerig"), std::string::npos) << msg;
    EXPECT_TRUE(fs::exists(cws / "logs/patch_match_stereo.log"));
    GTEST_SKIP() << "this machine's colmap has no CUDA; --depth-engine colmap refused as documented: " << msg;
  }
  const double cmed = MedianSphereDistance(cscan);
  std::printf("colmap engine: %d scan vertices, median distance to the sphere %.3f mm\n", int(cscan.V.rows()), cmed);
  EXPECT_LE(cmed, 0.5 * 880.0 / 1600.0);
}
}  // namespace
}  // namespace facerig::recon
