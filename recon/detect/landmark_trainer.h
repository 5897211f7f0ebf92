// Training a 68-point shape predictor (dlib's regression-tree cascade) on rendered views with known
// landmarks: hw_sim renders of subjects other than the ones the pipeline is evaluated on.
//
// Each sample's face box comes from the same HOG detector the pipeline runs (views where it finds no
// face are skipped and counted), and the image is cut to the same crop (face_landmarker.h), so the
// trees learn the box-to-points relation they meet at run time. Errors are reported per point in
// image pixels and as a fraction of the inter-ocular distance (outer eye corners 36 and 45), on the
// training faces and on held-out subjects (samples are split by `group`, never within a subject).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/detect/face_landmarker.h"

namespace facerig::recon {

struct LandmarkSample {
  GrayImage image;
  FacePoints points;          // true landmark pixels (corner convention); occluded ones where they project
  std::string group;          // subject (held-out split unit)
  std::string name;           // for messages: "<render dir>/<image>"
};

struct LandmarkTrainOptions {
  int cascade_depth = 10;        // regressors in the cascade
  int tree_depth = 4;            // splits per tree (2^depth leaves)
  int trees_per_level = 500;     // trees per cascade level
  double nu = 0.1;               // shrinkage (learning rate)
  int oversampling = 20;         // random initial shapes per training face
  int feature_pool_size = 400;   // pixel-pair candidates per level
  // Also train on every face mirrored left-right, its points' left and right roles swapped
  // (MirroredPoint): a face seen from the rig's left looks like another face seen from its right, lit
  // from the other side, so the predictor sees twice the faces for the same renders.
  bool mirror = true;
  int threads = 0;               // 0 = all cores
  double held_out_fraction = 0.2;  // of the groups (at least one when there are >= 2 groups)
  uint64_t seed = 1;
  DetectOptions detect;
  Status Check() const;
};

// The Multi-PIE 68-point index of point `i`'s mirror image (the jaw, brows, eyes, nostrils and mouth
// swap sides; the nose bridge and the midline points stay).
int MirroredPoint(int i);

struct LandmarkErrors {
  int faces = 0;
  double mean_px = 0;           // mean over faces and points of |predicted - true|
  double mean_iod = 0;          // the same divided per face by the inter-ocular distance
  double p95_px = 0;
};

struct LandmarkTrainReport {
  int samples = 0, no_face = 0;          // views given; views the detector missed (skipped)
  std::vector<std::string> held_out_groups;
  LandmarkErrors train, held_out;
  double seconds = 0;
};

// Trains and writes the model to `out_model` atomically. kInvalidArgument with too few usable faces.
Result<LandmarkTrainReport> TrainLandmarkModel(const std::vector<LandmarkSample>& samples,
                                               const LandmarkTrainOptions& options,
                                               const std::filesystem::path& out_model);

// Errors of `model` (detector + predictor, as the pipeline runs them) on samples.
LandmarkErrors EvaluateLandmarks(const FaceLandmarker& model, const std::vector<LandmarkSample>& samples,
                                 const DetectOptions& options, int* no_face = nullptr);

// Views of one `hwsim-render` output folder: images/<position>_<serial>.jpg with
// truth/params.json (serial -> view index) and truth/landmarks2d.json. Only positions starting with
// one of `position_prefixes` (empty = all). group = the truth's subject code.
Result<std::vector<LandmarkSample>> ReadRenderedViews(const std::filesystem::path& render_dir,
                                                      const std::vector<std::string>& position_prefixes = {"F"});

}  // namespace facerig::recon
