#include "recon/detect/face_landmarker.h"

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <system_error>

#include "recon/detect/dlib_frame.h"

namespace facerig::recon {

Status DetectOptions::Check() const {
  if (detect_width < 80) return MakeError(ErrorCode::kInvalidArgument, "detect_width must be >= 80 px");
  return OkStatus();
}

FaceCrop CropFor(const FaceBox& box) {
  FaceCrop c;
  const double w = box.Width(), h = box.y1 - box.y0;
  c.scale = kCropBoxPx / std::max(w, 1e-6);
  c.origin = Eigen::Vector2d(box.x0 - kCropMargin * w, box.y0 - kCropMargin * h);
  c.width = static_cast<int>(std::ceil((1 + 2 * kCropMargin) * w * c.scale));
  c.height = static_cast<int>(std::ceil((1 + 2 * kCropMargin) * h * c.scale));
  return c;
}

namespace detect_internal {

dlib::array2d<unsigned char> ToDlib(const GrayImage& g) {
  dlib::array2d<unsigned char> a(g.height, g.width);
  for (int y = 0; y < g.height; ++y) {
    for (int x = 0; x < g.width; ++x) a[y][x] = g.At(x, y);
  }
  return a;
}

DlibCrop MakeDlibCrop(const GrayImage& image, const FaceBox& box) {
  DlibCrop d;
  d.crop = CropFor(box);
  d.image = ToDlib(Resample(image, d.crop.origin, d.crop.scale, d.crop.width, d.crop.height));
  const Eigen::Vector2d q0 = d.crop.ToCrop({box.x0, box.y0}), q1 = d.crop.ToCrop({box.x1, box.y1});
  d.box = dlib::rectangle(std::lround(q0.x()), std::lround(q0.y()), std::lround(q1.x()) - 1, std::lround(q1.y()) - 1);
  return d;
}

}  // namespace detect_internal

using detect_internal::ToDlib;

struct FaceDetector::Impl {
  dlib::frontal_face_detector detector = dlib::get_frontal_face_detector();
  mutable std::mutex mutex;
};

FaceDetector::FaceDetector() : impl_(std::make_unique<Impl>()) {}
FaceDetector::~FaceDetector() = default;
FaceDetector::FaceDetector(FaceDetector&&) noexcept = default;
FaceDetector& FaceDetector::operator=(FaceDetector&&) noexcept = default;

std::vector<std::pair<FaceBox, double>> FaceDetector::Detect(const GrayImage& image, const DetectOptions& options) const {
  std::vector<std::pair<FaceBox, double>> out;
  if (image.width < 2 || image.height < 2) return out;
  const double s = double(options.detect_width) / image.width;
  const int h = std::max(1, static_cast<int>(std::lround(image.height * s)));
  auto img = ToDlib(Resample(image, Eigen::Vector2d::Zero(), s, options.detect_width, h));
  std::vector<dlib::rect_detection> dets;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->detector(img, dets, options.min_score);
  }
  std::sort(dets.begin(), dets.end(), [](const auto& a, const auto& b) { return a.detection_confidence > b.detection_confidence; });
  for (const auto& d : dets) {
    const auto& r = d.rect;
    out.emplace_back(FaceBox{r.left() / s, r.top() / s, (r.right() + 1) / s, (r.bottom() + 1) / s}, d.detection_confidence);
  }
  return out;
}

struct FaceLandmarker::Impl {
  FaceDetector detector;
  dlib::shape_predictor predictor;
};

FaceLandmarker::FaceLandmarker(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
FaceLandmarker::~FaceLandmarker() = default;
FaceLandmarker::FaceLandmarker(FaceLandmarker&&) noexcept = default;
FaceLandmarker& FaceLandmarker::operator=(FaceLandmarker&&) noexcept = default;

Result<FaceLandmarker> FaceLandmarker::Load(const std::filesystem::path& model) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(model, ec)) {
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no such landmark model (train one with `recon train-landmarks`)",
                                                       model.string()));
  }
  auto impl = std::make_unique<Impl>();
  try {
    dlib::deserialize(model.string()) >> impl->predictor;
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}: not a dlib shape predictor ({})", model.string(), e.what()));
  }
  if (impl->predictor.num_parts() != kNumFacePoints) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: the model has {} points, not {}", model.string(),
                                                              impl->predictor.num_parts(), kNumFacePoints));
  }
  return FaceLandmarker(std::move(impl));
}

std::vector<std::pair<FaceBox, double>> FaceLandmarker::DetectFaces(const GrayImage& image,
                                                                     const DetectOptions& options) const {
  return impl_->detector.Detect(image, options);
}

FacePoints FaceLandmarker::Predict(const GrayImage& image, const FaceBox& box) const {
  const detect_internal::DlibCrop d = detect_internal::MakeDlibCrop(image, box);
  dlib::full_object_detection shape = impl_->predictor(d.image, d.box);
  FacePoints p;
  for (int i = 0; i < kNumFacePoints; ++i) {
    const dlib::point& q = shape.part(i);
    p.row(i) = d.crop.ToImage(Eigen::Vector2d(q.x() + 0.5, q.y() + 0.5)).transpose();
  }
  return p;
}

Result<FaceLandmarks2d> FaceLandmarker::Detect(const GrayImage& image, const DetectOptions& options) const {
  FR_RETURN_IF_ERROR(options.Check());
  auto faces = DetectFaces(image, options);
  if (faces.empty()) return MakeError(ErrorCode::kNotFound, "no face detected");
  FaceLandmarks2d f;
  f.box = faces[0].first;
  f.score = faces[0].second;
  f.points = Predict(image, f.box);
  return f;
}

}  // namespace facerig::recon
