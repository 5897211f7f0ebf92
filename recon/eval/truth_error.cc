#include "recon/eval/truth_error.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace facerig::recon {

Status TruthBars::Check() const {
  if (!(face_mean_mm > 0) || !(landmark_mm > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "truth bars: face_mean_mm and landmark_mm must be > 0");
  }
  return OkStatus();
}

std::vector<int> TruthError::LandmarksOver(const TruthBars& bars) const {
  std::vector<int> over;
  for (int l = 0; l < landmark_mm.size(); ++l) {
    if (landmark_mm(l) > bars.landmark_mm) over.push_back(l);
  }
  return over;
}

bool TruthError::Within(const TruthBars& bars) const {
  return face_mean_mm <= bars.face_mean_mm && LandmarksOver(bars).empty();
}

nlohmann::json TruthError::ToJson(const TruthBars& bars) const {
  std::vector<double> lm(landmark_mm.data(), landmark_mm.data() + landmark_mm.size());
  return {{"face_mean_mm", face_mean_mm},
          {"face_p95_mm", face_p95_mm},
          {"face_max_mm", face_max_mm},
          {"narrow_face_mean_mm", narrow_face_mean_mm},
          {"face_mean_rigid_mm", face_mean_rigid_mm},
          {"landmark_mm", lm},
          {"landmark_max_mm", landmark_max_mm()},
          {"worst_landmark", worst_landmark},
          {"landmarks_over_bar", LandmarksOver(bars)},
          {"bars", {{"face_mean_mm", bars.face_mean_mm}, {"landmark_mm", bars.landmark_mm}}},
          {"within_bars", Within(bars)}};
}

Result<TruthError> CompareToTruth(const Template& tmpl, const Eigen::MatrixXd& tu, const Eigen::MatrixXd& truth) {
  const int nv = tmpl.num_vertices();
  if (tu.rows() != nv || tu.cols() != 3) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("TU mesh has {} vertices, the template {} (not a TU mesh?)", tu.rows(), nv));
  }
  if (truth.rows() < nv || truth.cols() != 3) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("truth mesh has {} vertices, fewer than the template's {}", truth.rows(), nv));
  }
  if (!tu.allFinite() || !truth.topRows(nv).allFinite()) {
    return MakeError(ErrorCode::kInvalidArgument, "non-finite vertex positions");
  }
  TruthError r;
  std::vector<double> face;
  double narrow = 0;
  int n_narrow = 0;
  for (int i = 0; i < nv; ++i) {
    if (!tmpl.InFace(i)) continue;
    const double e = (tu.row(i) - truth.row(i)).norm();
    face.push_back(e);
    if (tmpl.region[i] == Region::kNarrowFace) {
      narrow += e;
      ++n_narrow;
    }
  }
  if (face.empty()) return MakeError(ErrorCode::kInternal, "template has no face region");
  {
    Eigen::Matrix3Xd src(3, face.size()), dst(3, face.size());
    int k = 0;
    for (int i = 0; i < nv; ++i) {
      if (!tmpl.InFace(i)) continue;
      src.col(k) = tu.row(i).transpose();
      dst.col(k++) = truth.row(i).transpose();
    }
    const Eigen::Matrix4d T = Eigen::umeyama(src, dst, false);
    const Eigen::Matrix3Xd moved = (T.topLeftCorner<3, 3>() * src).colwise() + T.topRightCorner<3, 1>();
    r.face_mean_rigid_mm = (moved - dst).colwise().norm().mean();
  }
  for (double e : face) r.face_mean_mm += e / face.size();
  r.narrow_face_mean_mm = n_narrow ? narrow / n_narrow : 0;
  std::sort(face.begin(), face.end());
  r.face_p95_mm = face[face.size() * 95 / 100];
  r.face_max_mm = face.back();
  r.landmark_mm.resize(tmpl.landmarks.size());
  for (size_t l = 0; l < tmpl.landmarks.size(); ++l) {
    const int v = tmpl.landmarks[l];
    r.landmark_mm(l) = (tu.row(v) - truth.row(v)).norm();
  }
  if (r.landmark_mm.size()) r.landmark_mm.maxCoeff(&r.worst_landmark);
  return r;
}

}  // namespace facerig::recon
