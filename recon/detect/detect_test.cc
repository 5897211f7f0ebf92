#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>

#include "common/config/config_reader.h"
#include "common/rig/rig_spec.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/scene.h"
#include "recon/detect/face_landmarker.h"
#include "recon/detect/landmark_trainer.h"
#include "recon/testing/sim_scan.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;

fs::path TmpDir() {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "recon/detect/test_tmp";
  fs::create_directories(d);
  return d;
}

// The 30 frontal views of subject `seed` at 1/16 scale with their true landmark pixels.
std::vector<LandmarkSample> RenderSamples(uint64_t seed, const std::string& expression,
                                          const sim::RealismOptions& realism = {}) {
  const auto& w = testing::World();
  auto r = ConfigReader::Load(fs::path(FACERIG_SOURCE_DIR) / "config/rig.json");
  RigSpec rig = ReadRigSpec(*r, false);
  sim::SceneOptions so{1};
  so.realism = realism;
  sim::Scene3d scene(w.model, sim::MakeSubject(seed, 100, "", realism), sim::FindExpression(w.expressions, expression),
                     so);
  sim::RenderOptions ro;
  ro.seed = seed;
  std::vector<LandmarkSample> out;
  for (const auto& c0 : sim::MakeRigCameras(rig, sim::RigTarget(w.model))) {
    if (c0.name[0] != 'F') continue;
    RigCamera c = c0.Scaled(1.0 / 16);
    sim::Image8 img = scene.renderer().Render(c, ro);
    LandmarkSample s;
    s.image = ToGray(img.rgb, img.width, img.height);
    for (int l = 0; l < kNumFacePoints; ++l) {
      Eigen::Vector2d p;
      c.Project(scene.landmarks_mm().row(l).transpose(), &p);
      s.points.row(l) = p.transpose();
    }
    s.group = "seed" + std::to_string(seed);
    s.name = s.group + "/" + c.name;
    out.push_back(std::move(s));
  }
  return out;
}

TEST(GrayImage, ResampleKeepsGeometry) {
  GrayImage g{64, 32, std::vector<uint8_t>(64 * 32)};
  for (int y = 0; y < 32; ++y) {
    for (int x = 0; x < 64; ++x) g.pixels[y * 64 + x] = static_cast<uint8_t>(2 * x + 0);
  }
  // Identity.
  GrayImage id = Resample(g, Eigen::Vector2d::Zero(), 1.0, 64, 32);
  EXPECT_EQ(id.pixels, g.pixels);
  // x2 zoom of the region from (10, 4): dst pixel centre x + 0.5 maps to src 10 + (x + 0.5) / 2.
  GrayImage z = Resample(g, Eigen::Vector2d(10, 4), 2.0, 40, 20);
  for (int x = 1; x < 39; ++x) {
    const double src_centre = 10 + (x + 0.5) / 2 - 0.5;
    EXPECT_NEAR(z.At(x, 7), 2 * src_centre, 0.51) << x;
  }
  // /4 shrink averages: mean of 4 columns.
  GrayImage s = Resample(g, Eigen::Vector2d::Zero(), 0.25, 16, 8);
  EXPECT_NEAR(s.At(5, 3), 2 * (5 * 4 + 1.5), 0.51);
}

TEST(FaceCrop, RoundTrip) {
  FaceBox b{100, 50, 300, 250};
  FaceCrop c = CropFor(b);
  EXPECT_NEAR(c.scale, kCropBoxPx / 200, 1e-12);
  EXPECT_NEAR(c.ToCrop({100, 50}).x(), kCropMargin * kCropBoxPx, 1e-9);
  Eigen::Vector2d p(123.4, 201.7);
  EXPECT_NEAR((c.ToImage(c.ToCrop(p)) - p).norm(), 0, 1e-9);
  EXPECT_GE(c.width, static_cast<int>((1 + 2 * kCropMargin) * kCropBoxPx));
}

TEST(FaceLandmarker, BadModelFilesAreClearErrors) {
  auto missing = FaceLandmarker::Load(TmpDir() / "no_such_model.dat");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
  EXPECT_NE(missing.error().message.find("train-landmarks"), std::string::npos);
  fs::path junk = TmpDir() / "junk.dat";
  std::ofstream(junk) << "this is not a dlib model";
  auto bad = FaceLandmarker::Load(junk);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(bad.error().message.find("junk.dat"), std::string::npos);
  DetectOptions o;
  o.detect_width = 10;
  EXPECT_FALSE(o.Check().ok());
}

// The mean box-relative training shape placed in each box: what a predictor must beat.
double MeanShapeError(const std::vector<LandmarkSample>& train, const std::vector<LandmarkSample>& test,
                      const FaceLandmarker& m) {
  FacePoints mean = FacePoints::Zero();
  int n = 0;
  for (const auto& s : train) {
    auto f = m.DetectFaces(s.image, {});
    if (f.empty()) continue;
    const FaceBox& b = f[0].first;
    for (int l = 0; l < kNumFacePoints; ++l) {
      mean(l, 0) += (s.points(l, 0) - b.x0) / b.Width();
      mean(l, 1) += (s.points(l, 1) - b.y0) / (b.y1 - b.y0);
    }
    ++n;
  }
  mean /= n;
  double err = 0;
  int k = 0;
  for (const auto& s : test) {
    auto f = m.DetectFaces(s.image, {});
    if (f.empty()) continue;
    const FaceBox& b = f[0].first;
    for (int l = 0; l < kNumFacePoints; ++l) {
      Eigen::Vector2d p(b.x0 + mean(l, 0) * b.Width(), b.y0 + mean(l, 1) * (b.y1 - b.y0));
      err += (p - s.points.row(l).transpose()).norm();
      ++k;
    }
  }
  return err / k;
}

// The mirror map of the 68 points: an involution that swaps the sides and keeps the midline.
TEST(LandmarkTrainer, MirroredPointsSwapSides) {
  int fixed = 0;
  for (int i = 0; i < kNumFacePoints; ++i) {
    ASSERT_EQ(MirroredPoint(MirroredPoint(i)), i) << i;
    fixed += MirroredPoint(i) == i;
  }
  EXPECT_EQ(fixed, 10);              // nose bridge 27-30, nose tip 33, jaw tip 8, lips 51, 57, 62, 66
  EXPECT_EQ(MirroredPoint(36), 45);  // outer eye corners
  EXPECT_EQ(MirroredPoint(39), 42);  // inner eye corners
  EXPECT_EQ(MirroredPoint(48), 54);  // mouth corners
  EXPECT_EQ(MirroredPoint(60), 64);  // inner mouth corners
  EXPECT_EQ(MirroredPoint(31), 35);  // nostrils
  EXPECT_EQ(MirroredPoint(0), 16);   // jaw ends
  // On a rendered frontal view (F14) of an in-span subject, mirroring the true points about the face's
  // own midline (the mean x of the midline points): a midline point lands near itself, any other
  // nearer its partner than itself (the view is not exactly frontal, so not on it: the jaw's and the
  // brows' ends land 12 px from their partners, 0.1 of the eyes' distance).
  auto views = RenderSamples(201, "neutral", sim::RealismOptions::InSpan());
  const LandmarkSample* front = nullptr;
  for (const auto& v : views)
    if (v.name == "seed201/F14") front = &v;
  ASSERT_NE(front, nullptr);
  double mid = 0;
  for (int i : {27, 28, 29, 30, 33, 51, 57, 62, 66}) mid += front->points(i, 0) / 9;
  const double iod = (front->points.row(36) - front->points.row(45)).norm();
  for (int i = 0; i < kNumFacePoints; ++i) {
    const int j = MirroredPoint(i);
    const Eigen::Vector2d m(2 * mid - front->points(i, 0), front->points(i, 1));
    const double to_partner = (m - front->points.row(j).transpose()).norm();
    if (j == i) {
      EXPECT_LT(to_partner, 0.05 * iod) << i;
    } else {
      EXPECT_LT(to_partner, 0.5 * (m - front->points.row(i).transpose()).norm()) << i;
    }
  }
}

// A small model trained here: it must beat the mean shape on a subject it never saw.
TEST(LandmarkTrainer, LearnsBeyondTheMeanShape) {
  std::vector<LandmarkSample> samples;
  for (uint64_t seed : {201, 202, 203}) {
    for (auto& s : RenderSamples(seed, seed == 202 ? "smile" : "neutral")) samples.push_back(std::move(s));
  }
  LandmarkTrainOptions o;
  o.cascade_depth = 6;
  o.trees_per_level = 40;
  o.oversampling = 5;
  o.held_out_fraction = 0.34;  // one of the three subjects
  fs::path model_file = TmpDir() / "small.dat";
  auto rep = TrainLandmarkModel(samples, o, model_file);
  ASSERT_TRUE(rep.ok()) << rep.error().ToString();
  ASSERT_EQ(rep->held_out_groups.size(), 1u);
  EXPECT_EQ(rep->samples, 90);
  EXPECT_GE(rep->train.faces, 30);
  EXPECT_GE(rep->held_out.faces, 15);
  auto m = FaceLandmarker::Load(model_file);
  ASSERT_TRUE(m.ok());
  std::vector<LandmarkSample> train, test;
  for (const auto& s : samples) (s.group == rep->held_out_groups[0] ? test : train).push_back(s);
  const double baseline = MeanShapeError(train, test, *m);
  std::printf("small model: train %.2f px, held-out %.2f px (%.1f %% IOD); mean shape %.2f px; %.0f s\n",
              rep->train.mean_px, rep->held_out.mean_px, 100 * rep->held_out.mean_iod, baseline, rep->seconds);
  EXPECT_LT(rep->train.mean_px, rep->held_out.mean_px);
  EXPECT_LT(rep->held_out.mean_px, 0.75 * baseline);
  // Too few faces: a clear error, no model file.
  std::vector<LandmarkSample> few(samples.begin(), samples.begin() + 2);
  auto r2 = TrainLandmarkModel(few, o, TmpDir() / "few.dat");
  ASSERT_FALSE(r2.ok());
  EXPECT_FALSE(fs::exists(TmpDir() / "few.dat"));
}

// The model the pipeline uses (ctest fixture landmark_model: renders of seeds 101..112) on new subjects.
// The 4 % bar (issue #3) holds on in-span subjects in the template's frame; on the simulator's default
// subjects (out-of-model shape, head pose) it is not met yet: seed 31 neutral 4.2 %, seed 32
// mouth_stretch 3.5 % (issue #12's note). There the face must still be found in most views.
TEST(LandmarkModel, AccurateOnUnseenSubjects) {
  const fs::path p = testing::LandmarkModelPath();
  auto m = FaceLandmarker::Load(p);
  ASSERT_TRUE(m.ok()) << m.error().ToString() << " (ctest runs the landmark_model fixture first)";
  for (bool in_span : {true, false}) {
    for (auto [seed, expr] : {std::pair<uint64_t, const char*>{31, "neutral"}, {32, "mouth_stretch"}}) {
      auto samples = RenderSamples(seed, expr, in_span ? sim::RealismOptions::InSpan() : sim::RealismOptions{});
      int no_face = 0;
      LandmarkErrors e = EvaluateLandmarks(*m, samples, {}, &no_face);
      std::printf("%s seed %lu %s: face in %d of 30 views; mean %.2f px (%.1f %% IOD), p95 %.2f px\n",
                  in_span ? "in-span" : "out-of-model, posed", static_cast<unsigned long>(seed), expr, e.faces,
                  e.mean_px, 100 * e.mean_iod, e.p95_px);
      EXPECT_GE(e.faces, 18) << seed;
      if (in_span) {
        EXPECT_LT(e.mean_iod, 0.04) << seed;  // 4 % of the inter-ocular distance (~2.5 px here)
      }
    }
  }
}

// The standard iBUG 68-point model (Debian's libdlib-data) runs through the same path. Its points follow
// the iBUG annotators' conventions, not the template's vertices (measured: inner points 6.2 px from the
// template's, against 2 px for the model trained on renders and 17.7 px for the mean shape), and its
// jaw contour follows the silhouette; it is a fallback for real photos before a lab model exists.
TEST(LandmarkModel, AcceptsTheStandardIbugModel) {
  const fs::path p = "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";
  auto m = FaceLandmarker::Load(p);
  ASSERT_TRUE(m.ok()) << m.error().ToString() << " (deploy/install-deps.sh installs libdlib-data)";
  auto samples = RenderSamples(33, "neutral");
  double inner = 0;
  int n = 0;
  for (const auto& s : samples) {
    auto f = m->Detect(s.image, {});
    if (!f.ok()) continue;
    for (int l = kNumContourPoints; l < kNumFacePoints; ++l) inner += (f->points.row(l) - s.points.row(l)).norm();
    n += kNumFacePoints - kNumContourPoints;
  }
  ASSERT_GT(n, 0);
  std::printf("iBUG model: inner points mean %.2f px over %d views\n", inner / n, n / 51);
  EXPECT_LT(inner / n, 8.0);
}

}  // namespace
}  // namespace facerig::recon
