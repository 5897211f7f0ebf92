#include "recon/calib/rig_calibration.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <thread>

#include "common/base/log.h"
#include "common/base/time.h"
#include "common/camera/rig_design.h"
#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "common/jpeg/jpeg_file.h"
#include "recon/calib/sparse_model.h"
#include "recon/mvs/colmap_runner.h"
#include "recon/register/similarity.h"

namespace facerig::recon {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
constexpr double kPi = 3.14159265358979323846;

std::shared_ptr<spdlog::logger> Log() { return Logger("recon.calib"); }

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Angle between two rotations, deg.
double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  Eigen::AngleAxisd d(a * b.transpose());
  return std::abs(d.angle()) * 180 / kPi;
}

// Sphere through points: algebraic least squares (|x|^2 = 2 c.x + k), then Gauss-Newton on the
// geometric distance | |x - c| - r |, with points beyond 3 x the median residual dropped.
struct SphereFit {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0, rms = 0;
  int inliers = 0;
};
SphereFit FitSphere(const std::vector<Eigen::Vector3d>& pts) {
  SphereFit f;
  if (pts.size() < 10) return f;
  Eigen::MatrixXd A(pts.size(), 4);
  Eigen::VectorXd b(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    A.row(static_cast<Eigen::Index>(i)) << 2 * pts[i].x(), 2 * pts[i].y(), 2 * pts[i].z(), 1;
    b(static_cast<Eigen::Index>(i)) = pts[i].squaredNorm();
  }
  Eigen::Vector4d s = A.colPivHouseholderQr().solve(b);
  f.center = s.head<3>();
  f.radius = std::sqrt(std::max(0.0, s(3) + f.center.squaredNorm()));
  std::vector<char> keep(pts.size(), 1);
  for (int it = 0; it < 20; ++it) {
    std::vector<double> res;
    for (const auto& p : pts) res.push_back(std::abs((p - f.center).norm() - f.radius));
    double thr = 3 * Median(res) + 1e-12;
    Eigen::Matrix4d JtJ = Eigen::Matrix4d::Zero();
    Eigen::Vector4d Jtr = Eigen::Vector4d::Zero();
    double ss = 0;
    int n = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      keep[i] = res[i] <= thr;
      if (!keep[i]) continue;
      Eigen::Vector3d d = pts[i] - f.center;
      double nd = d.norm();
      if (nd == 0) continue;
      double r = nd - f.radius;
      Eigen::Vector4d J;
      J << -d / nd, -1;
      JtJ += J * J.transpose();
      Jtr += J * r;
      ss += r * r;
      ++n;
    }
    Eigen::Vector4d step = JtJ.ldlt().solve(-Jtr);
    f.center += step.head<3>();
    f.radius += step(3);
    f.rms = std::sqrt(ss / std::max(1, n));
    f.inliers = n;
    if (step.norm() < 1e-9 * f.radius) break;
  }
  return f;
}

// RigCamera in the rig frame from a COLMAP camera, for X_rig = s R X_model + t:
// x_cam (mm) = s (Rc X_model + tc) = Rc R^T (X_rig - t) + s tc.
RigCamera ToRigFrame(const RigCamera& c, const Similarity& g) {
  RigCamera out = c;
  out.R = c.R * g.R.transpose();
  out.t = -out.R * g.t + g.scale * c.t;
  return out;
}

Eigen::MatrixXd Centers(const std::vector<RigCamera>& cams) {
  Eigen::MatrixXd C(cams.size(), 3);
  for (size_t i = 0; i < cams.size(); ++i) C.row(static_cast<Eigen::Index>(i)) = cams[i].Center().transpose();
  return C;
}
}  // namespace

Status CalibrateOptions::Check() const {
  if (colmap.empty()) return MakeError(ErrorCode::kInvalidArgument, "calibrate: --colmap must name an executable");
  if (threads < 0) return MakeError(ErrorCode::kInvalidArgument, "calibrate: --threads must be >= 0");
  if (!(moved_mm > 0) || !(moved_deg > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "calibrate: --moved-mm and --moved-deg must be > 0");
  }
  if (!(max_focal_deviation > 0)) return MakeError(ErrorCode::kInvalidArgument, "calibrate: --max-focal-deviation must be > 0");
  if (!(max_median_reproj_px > 0)) return MakeError(ErrorCode::kInvalidArgument, "calibrate: --max-reproj-px must be > 0");
  return OkStatus();
}

std::vector<RigCamera> RigCalibration::Cameras() const {
  std::vector<RigCamera> out;
  for (const auto& c : cameras) out.push_back(c.camera);
  return out;
}

json RigCalibration::ToJson() const {
  json cams = json::array();
  for (const auto& c : cameras) {
    Eigen::Vector3d ctr = c.camera.Center();
    cams.push_back({{"position", c.camera.name}, {"serial", c.camera.serial}, {"reproj_px", c.reproj_px},
                    {"observations", c.observations}, {"center_mm", {ctr.x(), ctr.y(), ctr.z()}},
                    {"fx", c.camera.fx}, {"fy", c.camera.fy}, {"cx", c.camera.cx}, {"cy", c.camera.cy},
                    {"distortion", {c.camera.k1, c.camera.k2, c.camera.p1, c.camera.p2, c.camera.k3}},
                    {"design_offset_mm", c.design_offset_mm}, {"focal_vs_design", c.focal_vs_design}, {"design_angle_deg", c.design_angle_deg},
                    {"moved_mm", c.moved_mm}, {"moved_deg", c.moved_deg}, {"moved", c.moved}});
  }
  return {{"cameras", cams},
          {"registered", cameras.size()},
          {"missing", missing},
          {"median_reproj_px", median_reproj_px},
          {"points", points},
          {"scale_source", scale_source},
          {"target_radius_fit_mm", target_radius_fit},
          {"target_fit_rms_mm", target_fit_rms_mm},
          {"target_over_design_scale", nominal_scale_ratio},
          {"moved", moved},
          {"step_seconds", step_seconds},
          {"seconds", seconds}};
}

Result<std::vector<RigCamera>> DesignCameras(const RigSpec& rig) {
  std::vector<RigCamera> out;
  for (const auto& spec : rig.cameras) {
    auto d = DesignCamera(rig, spec);
    if (!d) {
      return MakeError(ErrorCode::kFailedPrecondition,
                       fmt::format("rig file: camera {} has no \"nominal\" pose or its model '{}' no lens_mm / "
                                   "sensor_width_mm; the calibration takes its frame and focal lengths from the design",
                                   spec.position, spec.model));
    }
    out.push_back(*d);
  }
  return out;
}

std::vector<CameraChange> CompareCalibrations(const std::vector<RigCamera>& a, const std::vector<RigCamera>& b,
                                              bool with_scale) {
  std::vector<const RigCamera*> pa, pb;
  for (const auto& cb : b) {
    auto it = std::find_if(a.begin(), a.end(), [&](const RigCamera& ca) { return ca.serial == cb.serial; });
    if (it == a.end()) continue;
    pa.push_back(&*it);
    pb.push_back(&cb);
  }
  std::vector<CameraChange> out;
  if (pa.size() < 3) return out;
  Eigen::MatrixXd A(pa.size(), 3), B(pa.size(), 3);
  for (size_t i = 0; i < pa.size(); ++i) {
    A.row(static_cast<Eigen::Index>(i)) = pa[i]->Center().transpose();
    B.row(static_cast<Eigen::Index>(i)) = pb[i]->Center().transpose();
  }
  // b's gauge onto a's; a moved camera must not steer the fit (0.5 mm floor on the rejection).
  Similarity g = FitSimilarityRobust(B, A, {}, 0.5, nullptr, with_scale);
  for (size_t i = 0; i < pa.size(); ++i) {
    CameraChange c;
    c.position = pb[i]->name;
    c.serial = pb[i]->serial;
    c.moved_mm = (g.Apply(Eigen::Vector3d(B.row(static_cast<Eigen::Index>(i)).transpose())) -
                  A.row(static_cast<Eigen::Index>(i)).transpose()).norm();
    // b's rotation in a's frame: R_b g.R^T.
    c.moved_deg = AngleDeg(pb[i]->R * g.R.transpose(), pa[i]->R);
    out.push_back(c);
  }
  return out;
}

Result<RigCalibration> CalibrateRig(const RigSpec& rig, const std::vector<TargetPhoto>& photos, const fs::path& ws,
                                    const CalibrateOptions& o, const std::vector<RigCamera>* previous) {
  FR_RETURN_IF_ERROR(o.Check());
  Stopwatch total;
  FR_ASSIGN_OR_RETURN(std::vector<RigCamera> design, DesignCameras(rig));
  RigCalibration out;
  std::error_code ec;
  fs::remove_all(ws / "images", ec);
  fs::remove_all(ws / "sparse", ec);
  fs::remove(ws / "database.db", ec);
  fs::create_directories(ws / "images", ec);
  fs::create_directories(ws / "logs", ec);
  if (ec) return MakeError(ErrorCode::kUnavailable, fmt::format("calibrate: {}: {}", ws.string(), ec.message()));

  // 1. The photos, named <position>_<serial>.jpg, grouped by camera model.
  std::map<std::string, std::vector<std::string>> by_model;  // model -> image names
  std::map<std::string, std::pair<int, int>> size_of_model;
  std::map<std::string, const RigCamera*> design_of;         // image name -> design camera
  for (const auto& p : photos) {
    auto it = std::find_if(design.begin(), design.end(), [&](const RigCamera& d) { return d.serial == p.serial; });
    if (it == design.end()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("calibrate: photo {} is of body {} which the rig file does not list", p.file.string(), p.serial));
    }
    FR_ASSIGN_OR_RETURN(std::string bytes, ReadFile(p.file));
    auto info = CheckJpeg(bytes);
    if (!info.ok()) return info.error().WithContext(fmt::format("calibrate: photo {} ({})", p.file.string(), p.position));
    std::string name = ImageName(*it);
    if (design_of.count(name)) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("calibrate: two photos of {} ({})", p.position, p.serial));
    }
    FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "images" / name, bytes));
    design_of[name] = &*it;
    auto [sz, fresh] = size_of_model.emplace(it->model, std::make_pair(info->width, info->height));
    if (!fresh && sz->second != std::make_pair(info->width, info->height)) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("calibrate: photos of {} bodies differ in size", it->model));
    }
    by_model[it->model].push_back(name);
  }
  if (design_of.size() < 3) {
    return MakeError(ErrorCode::kFailedPrecondition, fmt::format("calibrate: {} photos; at least 3 are needed", design_of.size()));
  }
  const int threads = o.threads > 0 ? o.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const std::string db = (ws / "database.db").string(), images = (ws / "images").string();
  auto run = [&](const std::string& label, ColmapStep step) -> Status {
    auto r = RunColmap(o.colmap, step, ws / "logs" / (label + ".log"));
    if (!r.ok()) return r.error().WithContext("calibrate: " + label);
    out.step_seconds[step.command] += r->seconds;
    Log()->info("calibrate: {} in {:.1f} s", label, r->seconds);
    return OkStatus();
  };

  // 2. Features, per camera model with its nominal intrinsics at the photos' scale.
  int group = 0;
  for (const auto& [model, names] : by_model) {
    const RigCamera& d = *design_of.at(names.front());
    auto [w, h] = size_of_model.at(model);
    double f = d.fx * w / d.width;
    std::string label = fmt::format("feature_extractor_{}", group++);
    fs::path list = ws / (label + "_images.txt");
    std::string text;
    for (const auto& n : names) text += n + "\n";
    FR_RETURN_IF_ERROR(AtomicWriteFile(list, text));
    FR_RETURN_IF_ERROR(run(label,
        {"feature_extractor",
         {"--database_path", db, "--image_path", images, "--image_list_path", list.string(),
          "--ImageReader.camera_model", "OPENCV", "--ImageReader.single_camera", "0",
          "--ImageReader.camera_params", fmt::format("{:.4f},{:.4f},{:.4f},{:.4f},0,0,0,0", f, f, 0.5 * w, 0.5 * h),
          "--SiftExtraction.use_gpu", "0", "--SiftExtraction.num_threads", std::to_string(threads)}}));
  }
  // 3. Matching of the pairs the design says overlap (optical axes within `pair_max_angle_deg`), then
  // incremental SfM with the intrinsics held (a two-view start cannot tell focal length from distance),
  // then a global bundle adjustment that refines them, then text.
  {
    std::string pairs;
    int n_pairs = 0;
    std::vector<std::pair<std::string, const RigCamera*>> named(design_of.begin(), design_of.end());
    const double cos_max = std::cos(o.pair_max_angle_deg * kPi / 180);
    for (size_t i = 0; i < named.size(); ++i) {
      for (size_t j = i + 1; j < named.size(); ++j) {
        if (named[i].second->R.row(2).dot(named[j].second->R.row(2)) < cos_max) continue;
        pairs += named[i].first + " " + named[j].first + "\n";
        ++n_pairs;
      }
    }
    FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "pairs.txt", pairs));
    Log()->info("calibrate: {} image pairs within {} deg of each other by design", n_pairs, o.pair_max_angle_deg);
  }
  FR_RETURN_IF_ERROR(run("matches_importer", {"matches_importer",
      {"--database_path", db, "--match_list_path", (ws / "pairs.txt").string(), "--match_type", "pairs",
       "--SiftMatching.use_gpu", "0", "--SiftMatching.num_threads", std::to_string(threads)}}));
  fs::create_directories(ws / "sparse" / "mapper", ec);
  FR_RETURN_IF_ERROR(run("mapper", {"mapper",
      {"--database_path", db, "--image_path", images, "--output_path", (ws / "sparse" / "mapper").string(),
       "--Mapper.multiple_models", "0", "--Mapper.ba_refine_focal_length", "0", "--Mapper.ba_refine_principal_point", "0",
       "--Mapper.ba_refine_extra_params", "0", "--Mapper.num_threads", std::to_string(threads)}}));
  fs::path model0 = ws / "sparse" / "mapper" / "0";
  if (!fs::exists(model0 / "cameras.bin")) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate: colmap mapper reconstructed nothing (log {}); are the photos of the "
                                 "calibration target (rigctl calibrate-rig)?", (ws / "logs" / "mapper.log").string()));
  }
  fs::create_directories(ws / "sparse" / "ba", ec);
  FR_RETURN_IF_ERROR(run("bundle_adjuster", {"bundle_adjuster",
      {"--input_path", model0.string(), "--output_path", (ws / "sparse" / "ba").string(),
       "--BundleAdjustment.refine_focal_length", "1", "--BundleAdjustment.refine_principal_point", "0",
       "--BundleAdjustment.refine_extra_params", "0", "--BundleAdjustment.max_num_iterations", "200"}}));
  fs::create_directories(ws / "sparse" / "txt", ec);
  FR_RETURN_IF_ERROR(run("model_converter", {"model_converter",
      {"--input_path", (ws / "sparse" / "ba").string(), "--output_path", (ws / "sparse" / "txt").string(),
       "--output_type", "TXT"}}));
  FR_ASSIGN_OR_RETURN(SparseModel sm, ReadSparseModel(ws / "sparse" / "txt"));

  // Registered images in rig order.
  std::vector<const SparseImage*> reg;
  std::vector<RigCamera> cams_model;
  for (const RigCamera& d : design) {
    auto it = std::find_if(sm.images.begin(), sm.images.end(), [&](const SparseImage& im) { return im.name == ImageName(d); });
    if (it == sm.images.end()) {
      if (design_of.count(ImageName(d))) out.missing.push_back(d.name);
      continue;
    }
    RigCamera c = it->camera;
    c.index = d.index;
    c.name = d.name;
    c.serial = d.serial;
    c.model = d.model;
    reg.push_back(&*it);
    cams_model.push_back(c);
  }
  if (reg.size() < 3) {
    return MakeError(ErrorCode::kFailedPrecondition, fmt::format("calibrate: only {} cameras registered (log {})",
                                                                 reg.size(), (ws / "logs" / "mapper.log").string()));
  }
  out.points = static_cast<int>(sm.points.size());

  // 4. The gauge: design frame, target scale.
  Eigen::MatrixXd C_model = Centers(cams_model), C_design(cams_model.size(), 3);
  for (size_t i = 0; i < cams_model.size(); ++i) {
    C_design.row(static_cast<Eigen::Index>(i)) = design[cams_model[i].index].Center().transpose();
  }
  Similarity g = FitSimilarityRobust(C_model, C_design, {}, 30.0);
  std::vector<Eigen::Vector3d> pts;
  for (const auto& [id, X] : sm.points) pts.push_back(g.Apply(X));
  SphereFit sphere = FitSphere(pts);
  if (rig.calibration_target.radius_mm > 0 && sphere.inliers >= 100 && sphere.radius > 0) {
    double k = rig.calibration_target.radius_mm / sphere.radius;
    out.scale_source = "target";
    out.nominal_scale_ratio = k;
    // Refit rotation and translation onto the design with the scale fixed at the target's.
    Eigen::MatrixXd scaled = C_model * (g.scale * k);
    Similarity r = FitSimilarityRobust(scaled, C_design, {}, 30.0, nullptr, /*with_scale=*/false);
    g = Similarity{g.scale * k, r.R, r.t};
    out.target_radius_fit = rig.calibration_target.radius_mm;
    out.target_fit_rms_mm = sphere.rms * k;
  } else {
    out.scale_source = "nominal";
    out.nominal_scale_ratio = 1;
    out.target_radius_fit = sphere.radius;
    out.target_fit_rms_mm = sphere.rms;
    Log()->warn("calibrate: no target sphere fitted ({} inliers); the metric scale is the design's", sphere.inliers);
  }

  // 5. Cameras in the rig frame, reprojection errors through RigCamera's model.
  std::vector<double> all_err;
  for (size_t i = 0; i < reg.size(); ++i) {
    CameraFit fit;
    fit.camera = ToRigFrame(cams_model[i], g);
    std::vector<double> err;
    for (size_t k = 0; k < reg[i]->points2d.size(); ++k) {
      auto it = sm.points.find(reg[i]->point3d_ids[k]);
      if (it == sm.points.end()) continue;
      Eigen::Vector2d px;
      if (!fit.camera.Project(g.Apply(it->second), &px)) continue;
      err.push_back((px - reg[i]->points2d[k]).norm());
    }
    fit.observations = static_cast<int>(err.size());
    all_err.insert(all_err.end(), err.begin(), err.end());
    fit.reproj_px = Median(err);
    const RigCamera& d = design[fit.camera.index];
    fit.design_offset_mm = (fit.camera.Center() - d.Center()).norm();
    fit.focal_vs_design = fit.camera.fx / (d.fx * fit.camera.width / d.width) - 1;
    fit.design_angle_deg = std::acos(std::clamp(fit.camera.R.row(2).dot(d.R.row(2)), -1.0, 1.0)) * 180 / kPi;
    out.cameras.push_back(fit);
  }
  out.median_reproj_px = Median(all_err);

  // 6. Against the previous calibration.
  if (previous && !previous->empty()) {
    auto changes = CompareCalibrations(*previous, out.Cameras());
    for (auto& fit : out.cameras) {
      auto it = std::find_if(changes.begin(), changes.end(), [&](const CameraChange& c) { return c.serial == fit.camera.serial; });
      if (it == changes.end()) continue;
      fit.moved_mm = it->moved_mm;
      fit.moved_deg = it->moved_deg;
      fit.moved = it->moved_mm > o.moved_mm || it->moved_deg > o.moved_deg;
      if (fit.moved) out.moved.push_back(fit.camera.name);
    }
  }
  out.seconds = total.s();

  // Outputs (params.json last: its presence marks a finished calibration).
  FR_RETURN_IF_ERROR(WriteColmapModel(ws / "colmap", out.Cameras()));
  FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "calibration.json", out.ToJson().dump(1) + "\n"));
  if (out.median_reproj_px > o.max_median_reproj_px) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate: median reprojection error {:.2f} px is above --max-reproj-px {:.2f} (report {})",
                                 out.median_reproj_px, o.max_median_reproj_px, (ws / "calibration.json").string()));
  }
  std::vector<std::string> off_lens;
  for (const auto& c : out.cameras) {
    if (std::abs(c.focal_vs_design) > o.max_focal_deviation) {
      off_lens.push_back(fmt::format("{} {:+.1f} %", c.camera.name, 100 * c.focal_vs_design));
    }
  }
  if (!off_lens.empty()) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate: {} bodies' focal lengths are further than --max-focal-deviation {:.0f} % "
                                 "from their lenses' ({}{}): the target photos do not fix focal length against "
                                 "distance; not used (report {})",
                                 off_lens.size(), 100 * o.max_focal_deviation,
                                 fmt::join(off_lens.begin(), off_lens.begin() + std::min<size_t>(6, off_lens.size()), ", "),
                                 off_lens.size() > 6 ? ", ..." : "", (ws / "calibration.json").string()));
  }
  FR_RETURN_IF_ERROR(WriteParamsJson(ws / "params.json", out.Cameras()));
  return out;
}

}  // namespace facerig::recon
