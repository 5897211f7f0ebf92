#include "recon/report/overlay.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "recon/register/similarity.h"

namespace facerig::recon {

Status OverlayOptions::Check() const {
  if (view_size < 64 || view_size > 8192) {
    return MakeError(ErrorCode::kInvalidArgument, "overlay: view_size must be in 64..8192 pixels");
  }
  if (!(residual_max_mm > 0) || !(hidden_mm >= 0) || !(margin >= 0 && margin < 1)) {
    return MakeError(ErrorCode::kInvalidArgument, "overlay: residual_max_mm > 0, hidden_mm >= 0, margin in [0, 1)");
  }
  return OkStatus();
}

std::array<uint8_t, 3> ResidualColour(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return {static_cast<uint8_t>(255 * std::clamp(2 * t - 1, 0.0, 1.0)),
          static_cast<uint8_t>(255 * (1 - std::abs(2 * t - 1))),
          static_cast<uint8_t>(255 * std::clamp(1 - 2 * t, 0.0, 1.0))};
}

namespace {

void Text(RgbImage* img, const std::string& s, int x, int y, double scale = 0.45) {
  cv::Mat m(img->height, img->width, CV_8UC3, img->rgb.data());
  cv::putText(m, s, cv::Point(x, y), cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(235, 235, 235), 1, cv::LINE_AA);
}

// The rotation of the best rigid fit (Umeyama, similarity.h) of the template's face vertices onto the
// TU mesh's: the template's axes in the TU mesh's frame.
Eigen::Matrix3d FaceRotation(const Template& tmpl, const Mesh& tu) {
  const std::vector<int>& ids = tmpl.face_vertices;
  Eigen::MatrixXd src(ids.size(), 3), dst(ids.size(), 3);
  for (size_t k = 0; k < ids.size(); ++k) {
    src.row(k) = tmpl.mesh.V.row(ids[k]);
    dst.row(k) = tu.V.row(ids[k]);
  }
  return FitSimilarity(src, dst, {}, /*with_scale=*/false).R;
}

}  // namespace

void AppendColourBar(RgbImage* img, double max_mm, const std::string& title, const std::string& grey_label) {
  const int strip = 64;
  const int w = img->width;
  img->rgb.resize(static_cast<size_t>(w) * (img->height + strip) * 3, 0);
  const int y0 = img->height;
  img->height += strip;
  for (int y = y0; y < img->height; ++y) {
    for (int x = 0; x < w; ++x) {
      uint8_t* p = img->at(x, y);
      p[0] = p[1] = p[2] = 24;
    }
  }
  const int x0 = 16, bar = std::max(64, std::min(w - 180, 400));
  for (int x = 0; x < bar && x0 + x < w; ++x) {
    const auto c = ResidualColour(static_cast<double>(x) / (bar - 1));
    for (int y = y0 + 24; y < y0 + 40; ++y) std::copy(c.begin(), c.end(), img->at(x0 + x, y));
  }
  Text(img, title, x0, y0 + 16);
  Text(img, "0", x0, y0 + 56);
  Text(img, fmt::format("{:g}", max_mm / 2), x0 + bar / 2 - 12, y0 + 56);
  Text(img, fmt::format("{:g} mm+", max_mm), std::max(x0, x0 + bar - 56), y0 + 56);
  if (!grey_label.empty() && x0 + bar + 40 < w) {
    for (int y = y0 + 24; y < y0 + 40; ++y) {
      for (int x = x0 + bar + 16; x < std::min(w, x0 + bar + 32); ++x) {
        uint8_t* p = img->at(x, y);
        p[0] = p[1] = p[2] = 128;
      }
    }
    Text(img, grey_label, x0 + bar + 38, y0 + 37);
  }
}

Result<RgbImage> RenderOverlay(const Template& tmpl, const Mesh& tu, const Eigen::VectorXd& residual_mm,
                               const SurfaceIndex& scan, const OverlayOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  const int n = tmpl.num_vertices();
  if (tu.V.rows() != n || tu.F.rows() == 0) {
    return MakeError(ErrorCode::kInvalidArgument, "overlay: the TU mesh does not have the template's vertices");
  }
  if (residual_mm.size() != n) return MakeError(ErrorCode::kInvalidArgument, "overlay: one residual per TU vertex");
  const Eigen::Matrix3d R = FaceRotation(tmpl, tu);
  const Eigen::Vector3d front = R.col(2), up = R.col(1);  // the template looks along +z, +y up
  SurfaceIndex tu_index(tu.V, tu.F);
  const double far = 2 * (tu.V.colwise().maxCoeff() - tu.V.colwise().minCoeff()).norm();
  const int size = o.view_size;
  RgbImage out;
  out.width = size * static_cast<int>(o.yaw_deg.size());
  out.height = size;
  out.rgb.assign(static_cast<size_t>(out.width) * out.height * 3, 0);
  for (size_t view = 0; view < o.yaw_deg.size(); ++view) {
    const double yaw = o.yaw_deg[view] * M_PI / 180;
    const Eigen::Vector3d c = (std::cos(yaw) * front + std::sin(yaw) * up.cross(front)).normalized();  // to the eye
    const Eigen::Vector3d right = up.cross(c).normalized();
    const Eigen::Vector3d upv = c.cross(right);
    // The view frames the narrow face (eyes, nose, mouth, cheeks) around its centre.
    Eigen::Vector3d mid = Eigen::Vector3d::Zero();
    int count = 0;
    for (int v = 0; v < n; ++v) {
      if (tmpl.region[v] != Region::kNarrowFace) continue;
      mid += tu.V.row(v).transpose();
      ++count;
    }
    if (count > 0) mid /= count;
    double half = 0;
    for (int v = 0; v < n; ++v) {
      if (tmpl.region[v] != Region::kNarrowFace) continue;
      const Eigen::Vector3d d = tu.V.row(v).transpose() - mid;
      half = std::max({half, std::abs(d.dot(right)), std::abs(d.dot(upv))});
    }
    if (!(half > 0)) return MakeError(ErrorCode::kInvalidArgument, "overlay: the TU mesh's face has no extent");
    half *= 1 + o.margin;
    const double pix = 2 * half / size;  // mm per pixel
    std::vector<Eigen::Vector3d> origins(static_cast<size_t>(size) * size), dirs(origins.size(), -c);
    for (int j = 0; j < size; ++j) {
      for (int i = 0; i < size; ++i) {
        origins[static_cast<size_t>(j) * size + i] =
            mid + right * (-half + (i + 0.5) * pix) + upv * (half - (j + 0.5) * pix) + c * far;
      }
    }
    std::vector<SurfacePoint> hs, ht;
    scan.Rays(origins, dirs, 0, 2 * far, &hs);
    tu_index.Rays(origins, dirs, 0, 2 * far, &ht);
    for (int j = 0; j < size; ++j) {
      for (int i = 0; i < size; ++i) {
        const size_t k = static_cast<size_t>(j) * size + i;
        uint8_t* p = out.at(static_cast<int>(view) * size + i, j);
        p[0] = p[1] = p[2] = 24;
        if (hs[k].found) {
          const double shade = 0.2 + 0.8 * std::abs(hs[k].normal.dot(c));
          p[0] = p[1] = p[2] = static_cast<uint8_t>(215 * shade);
        }
        if (!ht[k].found || (hs[k].found && ht[k].distance > hs[k].distance + o.hidden_mm)) continue;
        if (!hs[k].found) {
          const double shade = 0.3 + 0.7 * std::abs(ht[k].normal.dot(c));
          p[0] = static_cast<uint8_t>(40 * shade);
          p[1] = static_cast<uint8_t>(60 * shade);
          p[2] = static_cast<uint8_t>(130 * shade);
        }
        // On an edge: the distance to the nearest side (barycentric weight times the altitude onto
        // that side) under half a pixel.
        const int f = ht[k].triangle;
        const Eigen::Vector3d a = tu.V.row(tu.F(f, 0)), b = tu.V.row(tu.F(f, 1)), q = tu.V.row(tu.F(f, 2));
        const double area2 = (b - a).cross(q - a).norm();
        const double side[3] = {(q - b).norm(), (q - a).norm(), (b - a).norm()};  // opposite each corner
        double nearest = 1e9;
        for (int e = 0; e < 3; ++e) {
          if (side[e] > 0) nearest = std::min(nearest, ht[k].bary[e] * area2 / side[e]);
        }
        if (nearest > 0.5 * pix) continue;
        double r = 0, w = 0;
        bool unmatched = false;
        for (int e = 0; e < 3; ++e) {
          const double rv = residual_mm[tu.F(f, e)];
          if (rv < 0) unmatched = true;
          r += ht[k].bary[e] * rv;
          w += ht[k].bary[e];
        }
        if (unmatched || !(w > 0)) {
          p[0] = p[1] = p[2] = 128;
          continue;
        }
        const auto col = ResidualColour(r / w / o.residual_max_mm);
        std::copy(col.begin(), col.end(), p);
      }
    }
    Text(&out, o.yaw_deg[view] == 0 ? std::string("front") : fmt::format("yaw {:g} deg", o.yaw_deg[view]),
         static_cast<int>(view) * size + 10, 22, 0.6);
    if (view == 0) Text(&out, fmt::format("{:.0f} mm across", 2 * half), 10, size - 12);
  }
  AppendColourBar(&out, o.residual_max_mm, "TU mesh edges over the scan: residual to the scan (mm)", "unmatched");
  return out;
}

}  // namespace facerig::recon
