#include "recon/report/quality_report.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "recon/report/overlay.h"
#include "recon/uvmap/uv_raster.h"

namespace facerig::recon {
using json = nlohmann::json;

const char* LandmarkStatusName(LandmarkStatus s) {
  switch (s) {
    case LandmarkStatus::kMissing:
      return "missing";
    case LandmarkStatus::kIgnored:
      return "ignored_by_policy";
    case LandmarkStatus::kInconsistent:
      return "inconsistent";
    case LandmarkStatus::kOffScan:
      return "off_scan";
    case LandmarkStatus::kHeld:
      return "held";
    case LandmarkStatus::kFaded:
      return "faded";
    case LandmarkStatus::kUnexplained:
      return "unexplained";
  }
  return "?";
}

LandmarkStatus LandmarkStatusOf(const Registration& reg, const Eigen::MatrixXd& lms, int l, double residual_mm,
                                double held_mm, double off_scan_mm) {
  if (!lms.row(l).allFinite()) return LandmarkStatus::kMissing;
  if (l < static_cast<int>(reg.landmark_ignored.size()) && reg.landmark_ignored[l]) return LandmarkStatus::kIgnored;
  if (l < static_cast<int>(reg.landmark_confidence.size()) && !(reg.landmark_confidence[l] > 0)) {
    return LandmarkStatus::kIgnored;
  }
  if (l < static_cast<int>(reg.landmark_used.size()) && !reg.landmark_used[l]) return LandmarkStatus::kInconsistent;
  const double off = l < static_cast<int>(reg.landmark_scan_distance_mm.size()) ? reg.landmark_scan_distance_mm[l] : 0;
  if (off < 0 || off > off_scan_mm) return LandmarkStatus::kOffScan;
  if (reg.landmark_source == LandmarkSource::kDetected) return LandmarkStatus::kFaded;
  return residual_mm <= held_mm ? LandmarkStatus::kHeld : LandmarkStatus::kUnexplained;
}

QualityReport MakeQualityReport(const std::string& scan_name, const Template& tmpl, const Registration& reg,
                                const Eigen::MatrixXd& lms, const ReportOptions& o) {
  QualityReport r;
  const int n = tmpl.num_vertices();
  const std::vector<double> edges{0, 0.05, 0.1, 0.2, 0.5, 1, 2, 5};
  std::vector<int> hist(edges.size(), 0);
  int face = 0, matched = 0, unmatched = 0;
  double sum = 0;
  std::vector<double> res;
  for (int i = 0; i < n; ++i) {
    // Coverage is over the face the cameras could see (Registration::observed).
    if (!tmpl.InFace(i) || (!reg.observed.empty() && !reg.observed[i])) continue;
    ++face;
    double d = reg.nicp.residual_mm.size() == n ? reg.nicp.residual_mm[i] : -1;
    if (!reg.nicp.inlier.empty() && reg.nicp.inlier[i]) ++matched;
    if (d < 0) {
      ++unmatched;
      continue;
    }
    sum += d;
    res.push_back(d);
    int b = static_cast<int>(std::upper_bound(edges.begin(), edges.end(), d) - edges.begin()) - 1;
    ++hist[std::clamp(b, 0, static_cast<int>(hist.size()) - 1)];
  }
  const double mean = res.empty() ? -1 : sum / res.size();
  std::sort(res.begin(), res.end());
  const double p95 = res.empty() ? -1 : res[res.size() * 95 / 100];
  const double coverage = face ? double(matched) / face : 0;
  json bins = json::array();
  for (size_t b = 0; b < edges.size(); ++b) {
    bins.push_back({{"from_mm", edges[b]}, {"to_mm", b + 1 < edges.size() ? json(edges[b + 1]) : json("inf")},
                    {"vertices", hist[b]}});
  }
  json lm = json::array(), status = json::array();
  int dropped = 0, ignored = 0, unexplained = 0;
  double lm_max = 0;  // over the landmarks that guided the fit
  for (int l = 0; l < lms.rows(); ++l) {
    if (!lms.row(l).allFinite()) {
      lm.push_back(nullptr);
      status.push_back(LandmarkStatusName(LandmarkStatus::kMissing));
      continue;
    }
    const double e = (reg.tu.V.row(tmpl.landmarks[l]) - lms.row(l)).norm();
    lm.push_back(e);
    const LandmarkStatus st = LandmarkStatusOf(reg, lms, l, e, o.held_landmark_mm, o.off_scan_mm);
    status.push_back(LandmarkStatusName(st));
    unexplained += st == LandmarkStatus::kUnexplained;
    if (st == LandmarkStatus::kIgnored) {
      ++ignored;  // left out by policy: neither a rejection nor a residual to flag
      continue;
    }
    dropped += st == LandmarkStatus::kInconsistent;
    lm_max = std::max(lm_max, e);
  }
  if (coverage < o.min_coverage) r.flags.push_back("low_coverage");
  if (mean < 0 || mean > o.max_mean_residual_mm) r.flags.push_back("high_residual");
  if (dropped > o.max_dropped_landmarks) r.flags.push_back("landmarks_dropped");
  if (lm_max > o.max_landmark_mm) r.flags.push_back("landmark_far");
  if (unexplained > 0) r.flags.push_back("landmark_not_held");
  r.json = {
      {"scan", scan_name},
      {"unit", "mm"},
      {"face_vertices", face},
      {"coverage", coverage},
      {"residual", {{"mean_mm", mean}, {"p95_mm", p95}, {"unmatched_vertices", unmatched}, {"histogram", bins}}},
      {"landmarks",
       {{"residual_mm", lm},
        {"max_mm", lm_max},
        {"dropped", dropped},
        {"ignored_by_policy", ignored},
        {"confidence", reg.landmark_confidence},
        {"model_distance_mm", reg.landmark_model_mm},
        {"model_weight", reg.landmark_model_weight},
        {"model_meaning",
         "detected landmarks: distance from the shape model's landmark vertex and the NICP weight factor it "
         "gave (--detected-landmark-scale); -1 and 1 where not applied"},
        {"confidence_meaning",
         "each landmark's own weight factor in [0, 1] (1: none given; triangulated points: "
         "from their views' agreement)"},
        {"status", status},
        {"status_meaning",
         {{"held", fmt::format("annotated; its vertex within {} mm", o.held_landmark_mm)},
          {"faded", "detected: its term fades during NICP, the vertex follows the surface"},
          {"inconsistent", "dropped by the robust landmark fit: far from where the other landmarks put it"},
          {"off_scan",
           fmt::format("farther than {} mm from the scan's surface (a hole, beyond a crop)", o.off_scan_mm)},
          {"ignored_by_policy",
           "a detector's mobile point on an expression (recon register --expression-landmarks), or given confidence 0"},
          {"missing", "not given"},
          {"unexplained", "annotated, on the scan, used, and its vertex not held: flags landmark_not_held"}}},
        {"unexplained", unexplained}}},
      {"stages",
       {{"landmark_scale", reg.initial.scale},
        {"rigid_rms_mm", reg.rigid_rms_mm},
        {"unobserved_face_vertices", reg.unobserved_face_vertices},
        {"viewpoints", reg.observed.empty()     ? "none (every scan point taken as measured)"
                       : reg.generic_viewpoints ? "generic frontal"
                                                : "the scan's cameras"},
        {"model_rms_mm", reg.model.rms_mm},
        {"model_modes", reg.model.coefficients.size()},
        {"nicp_solves", reg.nicp.steps},
        {"nicp_vertex_level", VertexLevelName(reg.nicp.vertex_level)},
        {"nicp_factorizations", reg.nicp.factorizations},
        {"nicp_cg_iterations", reg.nicp.cg_iterations},
        {"nicp_seconds", reg.nicp.seconds_closest + reg.nicp.seconds_solve}}},
      {"flags", r.flags},
      {"pass", r.flags.empty()}};
  if (!reg.expression_basis.empty()) {
    r.json["stages"]["expression_basis"] = reg.expression_basis;
    r.json["stages"]["expression_misfit_mm"] = {{"transfer", reg.expression_misfit_transfer_mm},
                                                {"additive", reg.expression_misfit_additive_mm}};
  }
  return r;
}

void AddMapStats(QualityReport* r, const std::string& section, const json& stats) { r->json[section] = stats; }

Status WriteQualityReport(const std::filesystem::path& stem, const QualityReport& r, const Template& tmpl,
                          const Registration& reg, const ReportOptions& o, const SurfaceIndex* scan) {
  UvRaster ras = RasterizeUv(reg.tu, o.heatmap_size);
  const int n = o.heatmap_size;
  const bool have_residual = reg.nicp.residual_mm.size() == tmpl.num_vertices();
  RgbImage heat;
  heat.width = heat.height = n;
  heat.rgb.assign(static_cast<size_t>(n) * n * 3, 0);
  for (int i = 0; i < n * n; ++i) {
    int f = ras.tri[i];
    if (f < 0) continue;
    double d = 0, w = 0;
    bool any = false;
    for (int k = 0; k < 3; ++k) {
      int v = reg.tu.F(f, k);
      double rv = have_residual ? reg.nicp.residual_mm[v] : -1;
      if (rv < 0 || !tmpl.InFace(v)) continue;
      d += ras.bary[i][k] * rv;
      w += ras.bary[i][k];
      any = true;
    }
    uint8_t* px = &heat.rgb[static_cast<size_t>(i) * 3];
    if (!any) {
      px[0] = px[1] = px[2] = 96;
      continue;
    }
    const auto c = ResidualColour(d / w / o.heatmap_max_mm);
    std::copy(c.begin(), c.end(), px);
  }
  AppendColourBar(&heat, o.heatmap_max_mm, "face residual to the scan (mm), UV layout", "not measured");
  FR_ASSIGN_OR_RETURN(auto png, EncodePngRgb8(heat.rgb, heat.width, heat.height));
  FR_RETURN_IF_ERROR(AtomicWriteFile(std::filesystem::path(stem.string() + "_heatmap.png"), png));
  if (scan && have_residual) {
    OverlayOptions oo;
    oo.residual_max_mm = o.heatmap_max_mm;
    auto overlay = RenderOverlay(tmpl, reg.tu, reg.nicp.residual_mm, *scan, oo);
    if (!overlay.ok()) return overlay.error().WithContext("overlay picture");
    FR_ASSIGN_OR_RETURN(auto opng, EncodePngRgb8(overlay->rgb, overlay->width, overlay->height));
    FR_RETURN_IF_ERROR(AtomicWriteFile(std::filesystem::path(stem.string() + "_overlay.png"), opng));
  }
  return AtomicWriteFile(std::filesystem::path(stem.string() + ".json"), r.json.dump(1));
}

}  // namespace facerig::recon
