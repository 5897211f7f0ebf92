// 2D face landmarks in one photo: dlib's HOG face detector (the built-in frontal model) finds the
// face; a dlib shape predictor (an ensemble of regression trees, Kazemi and Sullivan 2014) places the
// 68 points (Multi-PIE / iBUG order) inside its box.
//
// Working frames: detection runs on the image resampled to DetectOptions::detect_width pixels wide
// (rig photos are 8K; at test scale they are a few hundred pixels); the predictor runs on a crop
// around the box resampled so the box is kCropBoxPx wide. Training (landmark_trainer.h) uses the same
// crop, so a model predicts in the frame it learned. The shape predictor is invariant to that
// similarity anyway, so the standard iBUG model (shape_predictor_68_face_landmarks.dat, trained on
// real photos) runs through the same path.
//
// Model file: dlib's serialized shape_predictor with 68 parts (what `recon train-landmarks` writes).
// Note the conventions differ: models trained on hw_sim renders place each point where the template's
// landmark vertex projects (the jaw line is fixed on the face); the iBUG model places the jaw points on
// the visible silhouette, which moves with the view.
//
// Pixels: corner convention (RigCamera's); dlib's integer pixel centres are converted.
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <memory>
#include <vector>

#include "common/base/result.h"
#include "recon/detect/gray_image.h"

namespace facerig::recon {

constexpr int kNumFacePoints = 68;
constexpr int kNumContourPoints = 17;   // 0..16: the jaw line
constexpr double kCropBoxPx = 320;      // box width in the predictor's crop
constexpr double kCropMargin = 0.5;     // crop = box grown by this fraction of its size on each side

using FacePoints = Eigen::Matrix<double, kNumFacePoints, 2>;  // pixels, corner convention

struct FaceBox {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // pixels, corner convention
  double Width() const { return x1 - x0; }
};

struct DetectOptions {
  // Images are resampled to this width for detection (the HOG detector finds faces >= 80 px; the
  // rig's faces fill about 40 % of a frontal view's width).
  int detect_width = 640;
  // Detections scoring below this are ignored (dlib's SVM margin; 0 = the model's own threshold).
  double min_score = 0.0;
  Status Check() const;
};

struct FaceLandmarks2d {
  FaceBox box;
  double score = 0;          // detector margin
  FacePoints points;
};

// The working crop of a face box: crop = Resample(image, origin, scale, width, height).
struct FaceCrop {
  Eigen::Vector2d origin;    // image pixel (corner convention) of the crop's corner
  double scale = 1;          // crop pixels per image pixel
  int width = 0, height = 0;
  Eigen::Vector2d ToCrop(const Eigen::Vector2d& p) const { return (p - origin) * scale; }
  Eigen::Vector2d ToImage(const Eigen::Vector2d& q) const { return origin + q / scale; }
};
FaceCrop CropFor(const FaceBox& box);

// dlib's HOG frontal face detector (its built-in model), on the image resampled to
// DetectOptions::detect_width. Needs no model file. One call at a time per detector (dlib keeps
// scratch state; calls are serialised).
class FaceDetector {
 public:
  FaceDetector();
  ~FaceDetector();
  FaceDetector(FaceDetector&&) noexcept;
  FaceDetector& operator=(FaceDetector&&) noexcept;
  // Faces found, best first, with the detector's margin.
  std::vector<std::pair<FaceBox, double>> Detect(const GrayImage& image, const DetectOptions& options) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class FaceLandmarker {
 public:
  // Loads a 68-point shape predictor; kNotFound / kInvalidArgument with the file named when the file
  // is missing, is not a dlib shape predictor or has another number of points.
  static Result<FaceLandmarker> Load(const std::filesystem::path& model);
  ~FaceLandmarker();
  FaceLandmarker(FaceLandmarker&&) noexcept;
  FaceLandmarker& operator=(FaceLandmarker&&) noexcept;

  // Faces found by the HOG detector, best first (FaceDetector::Detect).
  std::vector<std::pair<FaceBox, double>> DetectFaces(const GrayImage& image, const DetectOptions& options) const;
  // The 68 points inside `box`.
  FacePoints Predict(const GrayImage& image, const FaceBox& box) const;
  // The best face and its points; kNotFound when no face is detected.
  Result<FaceLandmarks2d> Detect(const GrayImage& image, const DetectOptions& options) const;

 private:
  struct Impl;
  explicit FaceLandmarker(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace facerig::recon
