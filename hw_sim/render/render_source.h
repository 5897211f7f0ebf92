// The sim cameras' ImageSource backed by the renderer: each exposure of body i returns view i of the
// subject in the expression being captured, rendered at the sim's image scale, as the JPEG a body
// writes (EXIF model, serial, time). Scenes are cached per (subject, expression, take). With
// motion_mm_per_s > 0 the head drifts (seeded direction) from the first exposure of a scene on, so a
// badly synchronised capture really is inconsistent across views. Each body renders through its own
// exposure and white balance, each shot with its own aperture flicker (hw_sim/rig/photometry.h).
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <mutex>

#include "common/rig/rig_spec.h"
#include "hw_sim/render/board.h"
#include "hw_sim/render/rig_layout.h"
#include "hw_sim/render/scene.h"
#include "hw_sim/render/target.h"
#include "hw_sim/rig/image_source.h"
#include "hw_sim/rig/photometry.h"

namespace facerig::sim {

struct RenderSourceOptions {
  std::filesystem::path ict_dir;          // ../shared/ict-facekit
  std::filesystem::path expressions_file; // config/expressions.json
  double image_scale = 1.0 / 8;           // against full resolution
  int levels = 2;                         // skin subdivision levels
  int supersample = 2;
  double motion_mm_per_s = 0;
  uint64_t seed = 1;                      // the rig as mounted, its calibration target, sensor noise
  int truth_texture = 1024;
  MountingTolerance mounting;             // how the mounted cameras deviate from the rig's design
  std::map<std::string, CameraDisplacement> moved;  // cameras knocked out of place (by position)
  PhotometryOptions photometry;           // bodies' exposure and colour, flash output (photometry.h)
};

class RenderSource : public ImageSource {
 public:
  static Result<std::unique_ptr<RenderSource>> Create(const RigSpec& rig, const RenderSourceOptions& options);
  Result<std::string> Capture(const Shot& shot) override;
  // Writes the ground truth of (subject, expression) as rendered into `dir`; for the calibration target,
  // the cameras (params.json, colmap/) and target.json (true centre and radius, mm).
  Status WriteTruthFor(const Scene& scene, const std::filesystem::path& dir);
  // The scene (built on first use).
  Result<const Scene3d*> SceneFor(const Scene& scene);
  // The calibration target in pose `pose` (built on first use); kFailedPrecondition if the rig file has
  // no calibration_target.
  Result<const TargetScene*> TargetFor(int pose);
  // The intrinsics board held before body `camera` in shot `shot`; kFailedPrecondition if the rig file
  // has no intrinsics_board.
  Result<BoardScene> BoardFor(int camera, int shot) const;
  const std::vector<RigCamera>& cameras() const { return scaled_; }  // at image scale
  const IctModel& model() const { return *model_; }
  // Body `camera`'s render settings: its fixed exposure and white balance, without a shot's flicker.
  RenderOptions render_options(int camera) const;
  const BodyPhotometry& photometry(int camera) const { return bodies_[camera]; }
  // ... and with the aperture flicker of its shot of `scene` (what Capture renders with).
  RenderOptions shot_options(int camera, const Scene& scene) const;

 private:
  RenderSource() = default;
  static std::string SceneKey(const Scene& scene);
  RenderSourceOptions opt_;
  std::shared_ptr<IctModel> model_;
  std::vector<ExpressionDef> expressions_;
  std::vector<RigCamera> scaled_;
  std::vector<BodyPhotometry> bodies_;  // per camera
  std::mutex mu_;
  std::string cached_key_;
  std::unique_ptr<Scene3d> cached_;
  CalibrationTarget target_spec_;
  IntrinsicsBoard board_spec_;
  Eigen::Vector3d aim_ = Eigen::Vector3d::Zero();
  std::unique_ptr<TargetScene> target_;  // the last target pose rendered
  std::map<std::string, MonoNs> first_exposure_;
};

// JPEG bytes as a body writes them: image plus EXIF.
Result<std::string> CameraJpeg(const Image8& img, const std::string& model, const std::string& serial,
                               const std::string& exif_time, int quality = 92);
// All views in a grid (`cols` columns, each cell `cell_width` px wide, aspect kept), for the README.
Image8 ContactSheet(const std::vector<Image8>& views, int cols, int cell_width);

}  // namespace facerig::sim
