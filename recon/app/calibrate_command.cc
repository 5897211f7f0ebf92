#include "recon/app/calibrate_command.h"

#include <fmt/format.h>

#include <algorithm>

#include "common/base/log.h"
#include "common/camera/rig_io.h"
#include "common/config/config_reader.h"
#include "common/fs/atomic_file.h"
#include "common/rig/rig_spec.h"
#include "common/session/layout.h"
#include "common/session/store.h"

namespace facerig::recon {

namespace fs = std::filesystem;

namespace {
std::shared_ptr<spdlog::logger> Log() { return Logger("recon.calibrate"); }
}  // namespace

fs::path RigFileOf(const fs::path& rig_file) {
  return rig_file.empty() ? fs::path(FACERIG_CONFIG_DIR) / "rig.json" : rig_file;
}

namespace {
Result<RigSpec> LoadRig(const fs::path& rig_file) {
  FR_ASSIGN_OR_RETURN(auto reader, ConfigReader::Load(RigFileOf(rig_file)));
  RigSpec rig = ReadRigSpec(reader, /*require_gpio=*/false);
  FR_RETURN_IF_ERROR(reader.Finish());
  return rig;
}

// The verified photos of a run of target or board captures (`pose`: the capture's placement or shot);
// a body without one is warned about, naming the capture.
struct RunPhoto {
  std::string position, serial, path;
  int pose = 0;
};
Result<std::vector<RunPhoto>> VerifiedPhotos(session::Store& store, const std::vector<session::CaptureRow>& run,
                                             const char* what) {
  std::vector<RunPhoto> out;
  for (const auto& c : run) {
    FR_ASSIGN_OR_RETURN(auto images, store.ImagesOf(c.id));
    for (const auto& im : images) {
      if (im.state != session::ImageState::kVerified || im.path.empty()) {
        Log()->warn("{} ({}) has no verified photo in {} capture {} (pose {})", im.position, im.serial, what, c.id,
                    c.target_pose);
        continue;
      }
      out.push_back({im.position, im.serial, im.path, c.target_pose});
    }
  }
  return out;
}

// The bodies' intrinsics `recon calibrate` holds, and the intrinsic calibration they came from (0:
// the lenses').
Result<int64_t> ChooseIntrinsics(session::Store& store, IntrinsicsSource source,
                                 std::map<std::string, RigCamera>* out) {
  out->clear();
  if (source == IntrinsicsSource::kLens) {
    Log()->info("intrinsics: the lenses' marked focal lengths (--intrinsics lens)");
    return int64_t{0};
  }
  FR_ASSIGN_OR_RETURN(auto latest, store.LatestIntrinsicCalibration());
  if (!latest) {
    const char* how = "photograph the board (`rigctl calibrate-intrinsics`) and run `recon calibrate-intrinsics`";
    if (source == IntrinsicsSource::kBoard) {
      return MakeError(ErrorCode::kFailedPrecondition,
                       fmt::format("calibrate: --intrinsics board, but no intrinsic calibration is recorded: {}", how));
    }
    Log()->warn("intrinsics: none recorded, so the lenses' marked focal lengths (centres several mm off: {})", how);
    return int64_t{0};
  }
  for (const auto& r : latest->second) {
    RigCamera c;
    c.name = r.position;
    c.serial = r.serial;
    c.width = r.width;
    c.height = r.height;
    c.fx = r.fx, c.fy = r.fy, c.cx = r.cx, c.cy = r.cy;
    c.k1 = r.k1, c.k2 = r.k2, c.p1 = r.p1, c.p2 = r.p2;
    (*out)[r.serial] = c;
  }
  Log()->info("intrinsics: intrinsic calibration {} of {} ({} bodies, median RMS {:.3f} px)", latest->first.id,
              latest->first.created_at, out->size(), latest->first.median_rms_px);
  return latest->first.id;
}
}  // namespace

Status RunCalibrateIntrinsics(const CalibrateIntrinsicsArgs& a) {
  FR_RETURN_IF_ERROR(a.options.Check());
  FR_ASSIGN_OR_RETURN(RigSpec rig, LoadRig(a.rig_file));
  FR_ASSIGN_OR_RETURN(auto store, session::Store::Open(a.db));
  FR_ASSIGN_OR_RETURN(auto run, store->LatestTargetRun(session::TargetKind::kBoard));
  if (run.empty()) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibrate-intrinsics: {} holds no photos of the intrinsics board; take them with "
                                 "`rigctl calibrate-intrinsics`",
                                 a.db.string()));
  }
  std::vector<BoardPhoto> photos;
  FR_ASSIGN_OR_RETURN(auto verified, VerifiedPhotos(*store, run, "board"));
  for (const auto& p : verified) photos.push_back({p.position, p.serial, p.path, p.pose});
  const fs::path out = a.out.empty() ? session::Layout::IntrinsicsDir(run.front().folder) : a.out;
  Log()->info("captures {}..{} ({} board shots), {} photos -> {}", run.front().id, run.back().id, run.size(),
              photos.size(), out.string());
  FR_ASSIGN_OR_RETURN(IntrinsicsCalibration cal, CalibrateIntrinsics(rig, photos, a.options));
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) return MakeError(ErrorCode::kIo, fmt::format("calibrate-intrinsics: {}: {}", out.string(), ec.message()));
  FR_RETURN_IF_ERROR(AtomicWriteFile(session::Layout::IntrinsicsFile(out), cal.ToJson().dump(1) + "\n"));
  session::IntrinsicCalibrationRow row;
  row.first_capture_id = run.front().id;
  row.last_capture_id = run.back().id;
  row.folder = fs::absolute(out).string();
  row.cameras = static_cast<int>(cal.bodies.size());
  row.median_rms_px = cal.median_rms_px;
  std::vector<session::CameraIntrinsicsRow> rows;
  for (const auto& b : cal.bodies) {
    const RigCamera& c = b.camera;
    rows.push_back(
        {c.serial, c.name, c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.k1, c.k2, c.p1, c.p2, b.views, b.rms_px});
  }
  FR_ASSIGN_OR_RETURN(int64_t id, store->SaveIntrinsicCalibration(row, rows));
  std::vector<double> sd;
  for (const auto& b : cal.bodies) sd.push_back(b.fx_sd_px / b.camera.fx);
  std::sort(sd.begin(), sd.end());
  Log()->info(
      "intrinsic calibration {}: {} bodies, median RMS {:.3f} px, focal length sd {:.3f} % (median; worst "
      "{:.3f} %), {:.0f} s -> {}",
      id, cal.bodies.size(), cal.median_rms_px, 100 * sd[sd.size() / 2], 100 * sd.back(), cal.seconds,
      session::Layout::IntrinsicsFile(out).string());
  if (!cal.failed.empty()) {
    std::vector<std::string> names;
    for (const auto& [pos, why] : cal.failed) {
      Log()->error("intrinsic calibration {}: {} not calibrated: {}", id, pos, why);
      names.push_back(pos);
    }
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("intrinsic calibration {}: {} bodies not calibrated ({}); photograph them again with "
                                 "`rigctl calibrate-intrinsics` (they keep the lenses' values until then)",
                                 id, names.size(), fmt::join(names, ", ")));
  }
  return OkStatus();
}

Status RunCalibrate(const CalibrateArgs& a) {
  FR_RETURN_IF_ERROR(a.options.Check());
  FR_ASSIGN_OR_RETURN(RigSpec rig, LoadRig(a.rig_file));
  FR_ASSIGN_OR_RETURN(auto store, session::Store::Open(a.db));
  CalibrateOptions options = a.options;
  FR_ASSIGN_OR_RETURN(int64_t intrinsics_id, ChooseIntrinsics(*store, a.intrinsics, &options.intrinsics));
  std::vector<session::CaptureRow> run;
  if (a.capture > 0) {
    FR_ASSIGN_OR_RETURN(auto one, store->GetCapture(a.capture));
    if (one.target != session::TargetKind::kSphere) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("calibrate: capture {} is not of the calibration target (--capture)", a.capture));
    }
    run.push_back(one);
  } else {
    FR_ASSIGN_OR_RETURN(run, store->LatestTargetRun());
    if (run.empty()) {
      return MakeError(ErrorCode::kFailedPrecondition,
                       fmt::format("calibrate: {} holds no photos of the calibration target; take them with "
                                   "`rigctl calibrate-rig`",
                                   a.db.string()));
    }
  }
  const session::CaptureRow& cap = run.front();
  std::vector<TargetPhoto> photos;
  FR_ASSIGN_OR_RETURN(auto verified, VerifiedPhotos(*store, run, "target"));
  for (const auto& p : verified) photos.push_back({p.position, p.serial, p.path, p.pose});
  // The calibration before (for moved cameras).
  std::vector<RigCamera> previous;
  FR_ASSIGN_OR_RETURN(auto prev, store->LatestRigCalibration(cap.id));
  if (prev) {
    auto cams = ReadParamsJson(session::Layout::CamerasFile(prev->folder));
    if (cams.ok()) {
      previous = *cams;
    } else {
      Log()->warn("previous calibration {}: {}", prev->id, cams.error().ToString());
    }
  }
  fs::path out = a.out.empty() ? session::Layout::GeometryDir(cap.folder) : a.out;
  Log()->info("captures {}..{} ({} target placement(s)), {} photos -> {}", run.front().id, run.back().id, run.size(),
              photos.size(), out.string());
  FR_ASSIGN_OR_RETURN(RigCalibration cal,
                      CalibrateRig(rig, photos, out, options, previous.empty() ? nullptr : &previous));
  session::RigCalibrationRow row;
  row.first_capture_id = run.front().id;
  row.last_capture_id = run.back().id;
  row.folder = fs::absolute(out).string();
  row.cameras = static_cast<int>(cal.cameras.size());
  row.median_reproj_px = cal.median_reproj_px;
  row.scale_source = cal.scale_source;
  row.previous_id = prev && !previous.empty() ? prev->id : 0;
  row.moved = fmt::format("{}", fmt::join(cal.moved, ","));
  row.intrinsics_id = intrinsics_id;
  std::vector<session::CameraGeometryRow> geo;
  for (const auto& c : cal.cameras) {
    session::CameraGeometryRow g;
    g.serial = c.camera.serial;
    g.position = c.camera.name;
    g.reproj_px = c.reproj_px;
    g.observations = c.observations;
    Eigen::Vector3d ctr = c.camera.Center();
    for (int k = 0; k < 3; ++k) g.center_mm[k] = ctr(k);
    g.moved_mm = c.moved_mm;
    g.moved_deg = c.moved_deg;
    g.moved_image_px = c.moved_motion_px;
    g.moved_threshold_px = c.moved_threshold_px;
    geo.push_back(g);
  }
  FR_ASSIGN_OR_RETURN(int64_t id, store->SaveRigCalibration(row, geo));
  Log()->info(
      "calibration {}: {} cameras from {} placement(s), median reprojection {:.3f} px, {} target points, {}scale "
      "from the {} (target/design {:.5f}), {:.0f} s -> {}",
      id, cal.cameras.size(), cal.placements, cal.median_reproj_px, cal.points,
      cal.placements > 1
          ? fmt::format("centres agree across placements to {:.2f} mm (median), ", cal.placement_spread_mm)
          : std::string(),
      cal.scale_source, cal.nominal_scale_ratio, cal.seconds, session::Layout::CamerasFile(out).string());
  for (const auto& m : cal.missing)
    Log()->error("calibration {}: camera {} did not register (no params for it)", id, m);
  for (const auto& c : cal.cameras) {
    if (c.moved) {
      Log()->warn(
          "calibration {}: camera {} ({}) MOVED since calibration {}: its photos moved {:.2f} px against it (names "
          "above {:.2f} px: --moved-mm / --moved-deg); refitted {:.2f} +- {:.2f} mm, {:.3f} +- {:.3f} deg",
          id, c.camera.name, c.camera.serial, row.previous_id, c.moved_motion_px, c.moved_threshold_px, c.moved_mm,
          c.moved_sd_mm, c.moved_deg, c.moved_sd_deg);
    }
  }
  if (!cal.missing.empty()) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibration {}: {} camera(s) not calibrated: {} (see {})", id, cal.missing.size(),
                                 fmt::join(cal.missing, ", "), (out / "calibration.json").string()));
  }
  return OkStatus();
}

}  // namespace facerig::recon
