#include "recon/triangulate/auto_landmarks.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "common/camera/rig_io.h"

namespace facerig::recon {

Status AutoLandmarkOptions::Check() const {
  FR_RETURN_IF_ERROR(detect.Check());
  FR_RETURN_IF_ERROR(triangulate.Check());
  if (min_views < 2) return MakeError(ErrorCode::kInvalidArgument, "min_views must be >= 2");
  const int most = contour ? kNumFacePoints : kNumFacePoints - kNumContourPoints;
  if (min_landmarks < 4 || min_landmarks > most) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("min_landmarks must be in 4..{}", most));
  }
  if (!(snap_max_mm >= 0)) return MakeError(ErrorCode::kInvalidArgument, "snap_max_mm must be >= 0");
  if (!(shared_error_mm > 0)) return MakeError(ErrorCode::kInvalidArgument, "shared_error_mm must be > 0");
  return OkStatus();
}

namespace {
nlohmann::json Vec(const Eigen::VectorXd& v) {
  nlohmann::json a = nlohmann::json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(std::isfinite(v(i)) ? nlohmann::json(std::round(v(i) * 1e3) / 1e3) : nlohmann::json());
  return a;
}
}  // namespace

nlohmann::json AutoLandmarks::Report() const {
  int present = 0, snapped = 0;
  for (int i = 0; i < landmarks.rows(); ++i) {
    present += landmarks.row(i).allFinite();
    snapped += std::isfinite(snap_mm(i));
  }
  std::vector<int> in(inliers.data(), inliers.data() + inliers.size());
  return {{"source", "automatic (2D detector on photos, triangulated, snapped to the scan)"},
          {"jaw_contour", contour ? "used" : "left out"},
          {"photos_with_face", detected},
          {"photos_without_face", no_face},
          {"dropped_views", dropped_views},
          {"landmarks_present", present},
          {"landmarks_snapped", snapped},
          {"inliers", in},
          {"reprojection_rms_px", Vec(rms_px)},
          {"sigma_mm", Vec(sigma_mm)},
          {"confidence", Vec(confidence)},
          {"snap_mm", Vec(snap_mm)}};
}

Result<AutoLandmarks> DetectLandmarks3d(const std::vector<Photo>& photos, const FaceLandmarker& landmarker,
                                        const SurfaceIndex* scan, const AutoLandmarkOptions& options) {
  FR_RETURN_IF_ERROR(options.Check());
  AutoLandmarks out;
  out.contour = options.contour;
  std::vector<LandmarkView> views;
  for (const Photo& p : photos) {
    if (!PositionChosen(p.camera.name, options.positions)) continue;
    GrayImage g = ToGray(p.rgb, p.width, p.height);
    auto f = landmarker.Detect(g, options.detect);
    if (!f.ok()) {
      out.no_face.push_back(p.camera.name);
      continue;
    }
    out.detected.push_back(p.camera.name);
    views.push_back(LandmarkView{p.camera, f->points, f->box.Width(), p.camera.name});
  }
  if (static_cast<int>(views.size()) < options.min_views) {
    return MakeError(ErrorCode::kNotFound, fmt::format("landmarks: a face was found in {} of the photos (need {}; {} had none)",
                                                       views.size(), options.min_views, out.no_face.size()));
  }
  FR_ASSIGN_OR_RETURN(auto tri, TriangulateLandmarks(views, options.triangulate));
  out.landmarks = tri.points;
  out.inliers = tri.inliers;
  out.rms_px = tri.rms_px;
  out.sigma_mm = tri.sigma_mm;
  out.confidence = Eigen::VectorXd::Zero(kNumFacePoints);
  out.dropped_views = tri.dropped_views;
  out.snap_mm = Eigen::VectorXd::Constant(kNumFacePoints, std::numeric_limits<double>::quiet_NaN());
  int present = 0;
  for (int l = 0; l < kNumFacePoints; ++l) {
    if (!options.contour && l < kNumContourPoints) out.landmarks.row(l).setConstant(std::numeric_limits<double>::quiet_NaN());
    if (!out.landmarks.row(l).allFinite()) continue;
    ++present;
    const double b2 = options.shared_error_mm * options.shared_error_mm, s = out.sigma_mm(l);
    out.confidence(l) = std::isfinite(s) ? b2 / (b2 + s * s) : b2 / (b2 + b2);  // no sigma: as unsure as the bias
    if (!scan) continue;
    const SurfacePoint sp = scan->Closest(out.landmarks.row(l).transpose(), options.snap_max_mm);
    if (!sp.found) continue;
    out.snap_mm(l) = sp.distance;
    out.landmarks.row(l) = sp.point.transpose();
  }
  if (present < options.min_landmarks) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("landmarks: only {} of 68 points triangulated from {} views (need {})", present,
                                 views.size(), options.min_landmarks));
  }
  return out;
}

}  // namespace facerig::recon
