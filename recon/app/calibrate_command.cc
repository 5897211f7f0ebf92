#include "recon/app/calibrate_command.h"

#include <fmt/format.h>

#include "common/base/log.h"
#include "common/camera/rig_io.h"
#include "common/config/config_reader.h"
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

Status RunCalibrate(const CalibrateArgs& a) {
  FR_RETURN_IF_ERROR(a.options.Check());
  FR_ASSIGN_OR_RETURN(auto reader, ConfigReader::Load(RigFileOf(a.rig_file)));
  RigSpec rig = ReadRigSpec(reader, /*require_gpio=*/false);
  FR_RETURN_IF_ERROR(reader.Finish());
  FR_ASSIGN_OR_RETURN(auto store, session::Store::Open(a.db));
  std::vector<session::CaptureRow> run;
  if (a.capture > 0) {
    FR_ASSIGN_OR_RETURN(auto one, store->GetCapture(a.capture));
    if (one.target_pose < 0) {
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
  for (const auto& c : run) {
    FR_ASSIGN_OR_RETURN(auto images, store->ImagesOf(c.id));
    for (const auto& im : images) {
      if (im.state != session::ImageState::kVerified || im.path.empty()) {
        Log()->warn("{} ({}) has no verified photo in capture {} (placement {})", im.position, im.serial, c.id,
                    c.target_pose);
        continue;
      }
      photos.push_back({im.position, im.serial, im.path, c.target_pose});
    }
  }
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
                      CalibrateRig(rig, photos, out, a.options, previous.empty() ? nullptr : &previous));
  session::RigCalibrationRow row;
  row.first_capture_id = run.front().id;
  row.last_capture_id = run.back().id;
  row.folder = fs::absolute(out).string();
  row.cameras = static_cast<int>(cal.cameras.size());
  row.median_reproj_px = cal.median_reproj_px;
  row.scale_source = cal.scale_source;
  row.previous_id = prev && !previous.empty() ? prev->id : 0;
  row.moved = fmt::format("{}", fmt::join(cal.moved, ","));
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
      Log()->warn("calibration {}: camera {} ({}) MOVED since calibration {}: {:.2f} mm, {:.3f} deg", id, c.camera.name,
                  c.camera.serial, row.previous_id, c.moved_mm, c.moved_deg);
    }
  }
  if (!cal.missing.empty()) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("calibration {}: {} camera(s) not calibrated: {} (see {})", id, cal.missing.size(),
                                 fmt::join(cal.missing, ", "), (out / "calibration.json").string()));
  }
  return OkStatus();
}

Result<SessionCalibration> FindSessionCalibration(session::Store& store, int64_t first_capture_id) {
  FR_ASSIGN_OR_RETURN(auto row, store.LatestRigCalibration(first_capture_id));
  if (!row) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     "no rig calibration from before this session's captures: photograph the target "
                     "(`rigctl calibrate-rig`), run `recon calibrate --db ...`, or give --calibration params.json");
  }
  SessionCalibration s;
  s.id = row->id;
  s.params = session::Layout::CamerasFile(row->folder);
  s.median_reproj_px = row->median_reproj_px;
  s.moved = row->moved;
  return s;
}

}  // namespace facerig::recon
