#include "hw_sim/render/render_source.h"
#include "hw_sim/render/rig_layout.h"

#include <fmt/format.h>

#include <cmath>

#include <nlohmann/json.hpp>

#include "common/base/hash.h"
#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "common/jpeg/jpeg_file.h"

namespace facerig::sim {

Result<std::unique_ptr<RenderSource>> RenderSource::Create(const RigSpec& rig, const RenderSourceOptions& o) {
  auto src = std::unique_ptr<RenderSource>(new RenderSource());
  src->opt_ = o;
  FR_ASSIGN_OR_RETURN(IctModel m, LoadIctModel(o.ict_dir));
  src->model_ = std::make_shared<IctModel>(std::move(m));
  FR_ASSIGN_OR_RETURN(src->expressions_, LoadExpressions(o.expressions_file, src->model_->expression_names));
  src->aim_ = RigTarget(*src->model_);
  src->target_spec_ = rig.calibration_target;
  src->board_spec_ = rig.intrinsics_board;
  for (const RigCamera& c : MakeRigCameras(rig, src->aim_, o.seed, o.mounting, o.moved)) {
    src->scaled_.push_back(c.Scaled(o.image_scale));
    src->bodies_.push_back(MakeBodyPhotometry(c.model, c.index, o.seed, o.photometry));
  }
  return src;
}

Result<const TargetScene*> RenderSource::TargetFor(int pose) {
  if (target_spec_.radius_mm <= 0) {
    return MakeError(ErrorCode::kFailedPrecondition, "the rig file has no calibration_target to photograph");
  }
  if (!target_ || target_->pose() != pose) target_ = std::make_unique<TargetScene>(target_spec_, aim_, pose, opt_.seed);
  return target_.get();
}

Result<BoardScene> RenderSource::BoardFor(int camera, int shot) const {
  if (board_spec_.columns <= 0) {
    return MakeError(ErrorCode::kFailedPrecondition, "the rig file has no intrinsics_board to photograph");
  }
  return BoardScene(board_spec_, scaled_.at(camera), aim_, shot, opt_.seed);
}

RenderOptions RenderSource::render_options(int camera) const {
  RenderOptions r;
  r.supersample = opt_.supersample;
  r.seed = opt_.seed * 1000003 + static_cast<uint64_t>(camera);
  if (camera >= 0 && camera < static_cast<int>(bodies_.size())) {
    r.exposure = bodies_[camera].exposure;
    r.white_balance = bodies_[camera].white_balance;
  }
  return r;
}

std::string RenderSource::SceneKey(const Scene& scene) {
  return fmt::format("{}|{}|{}", scene.subject, scene.expression, scene.take);
}

RenderOptions RenderSource::shot_options(int camera, const Scene& scene) const {
  RenderOptions r = render_options(camera);
  r.exposure *= ShotFlicker(opt_.seed, camera, std::hash<std::string>{}(SceneKey(scene)), opt_.photometry);
  return r;
}

Result<const Scene3d*> RenderSource::SceneFor(const Scene& scene) {
  std::string key = SceneKey(scene);
  if (cached_ && cached_key_ == key) return cached_.get();
  uint64_t seed = scene.subject_seed ? scene.subject_seed : std::hash<std::string>{}(scene.subject);
  Subject s = MakeSubject(seed, static_cast<int>(model_->identity.size()), scene.subject.empty() ? "" : scene.subject);
  const ExpressionDef* e = FindExpression(expressions_, scene.expression);
  SceneOptions so;
  so.levels = opt_.levels;
  so.take = scene.take;
  so.photometry = opt_.photometry;
  cached_ = std::make_unique<Scene3d>(*model_, s, e, so);
  cached_key_ = key;
  return cached_.get();
}

Result<std::string> RenderSource::Capture(const Shot& shot) {
  std::lock_guard lock(mu_);
  if (shot.camera < 0 || shot.camera >= static_cast<int>(scaled_.size())) {
    return MakeError(ErrorCode::kInvalidArgument, "shot of an unknown camera");
  }
  if (shot.scene.target_pose >= 0) {
    FR_ASSIGN_OR_RETURN(const TargetScene* target, TargetFor(shot.scene.target_pose));
    RenderOptions ro = render_options(shot.camera);
    ro.exposure *= ShotFlicker(opt_.seed, shot.camera, Mix64(0x7A59E7ull + static_cast<uint64_t>(shot.scene.target_pose)), opt_.photometry);
    Image8 img = target->renderer().Render(scaled_[shot.camera], ro);
    return CameraJpeg(img, shot.model, shot.serial, shot.wall_time);
  }
  if (shot.scene.board_shot >= 0) {
    FR_ASSIGN_OR_RETURN(BoardScene board, BoardFor(shot.camera, shot.scene.board_shot));
    RenderOptions ro = render_options(shot.camera);
    ro.exposure *= ShotFlicker(opt_.seed, shot.camera, Mix64(0xB0A2Dull + static_cast<uint64_t>(shot.scene.board_shot)),
                               opt_.photometry);
    return CameraJpeg(board.renderer().Render(scaled_[shot.camera], ro), shot.model, shot.serial, shot.wall_time);
  }
  if (shot.scene.subject.empty()) {
    // Nobody in the rig (calibration shots): the dark, evenly lit background.
    Image8 empty;
    empty.width = scaled_[shot.camera].width;
    empty.height = scaled_[shot.camera].height;
    empty.rgb.assign(static_cast<size_t>(empty.width) * empty.height * 3, 38);
    return CameraJpeg(empty, shot.model, shot.serial, shot.wall_time);
  }
  FR_ASSIGN_OR_RETURN(const Scene3d* scene, SceneFor(shot.scene));
  RigCamera cam = scaled_[shot.camera];
  if (opt_.motion_mm_per_s > 0) {
    std::string key = cached_key_;
    auto [it, inserted] = first_exposure_.emplace(key, shot.exposure_ns);
    double dt_s = NsToMs(shot.exposure_ns - it->second) / 1e3;
    Eigen::Vector3d dir = Eigen::Vector3d(0.6, 0.3, 0.74).normalized();
    cam.t += cam.R * (dir * opt_.motion_mm_per_s * dt_s);  // X' = X + d  ->  t' = t + R d
  }
  Image8 img = scene->renderer().Render(cam, shot_options(shot.camera, shot.scene));
  if (shot.light < 1) {
    // The frame missed the rig's flash: the sensor saw only the modelling light (linear in the
    // scene's radiance, so the display values scale by light^(1/2.2)).
    const double k = std::pow(std::max(0.0, shot.light), 1 / 2.2);
    for (auto& v : img.rgb) v = static_cast<uint8_t>(std::lround(v * k));
  }
  return CameraJpeg(img, shot.model, shot.serial, shot.wall_time);
}

Status RenderSource::WriteTruthFor(const Scene& scene, const std::filesystem::path& dir) {
  std::lock_guard lock(mu_);
  if (scene.target_pose >= 0) {
    FR_ASSIGN_OR_RETURN(const TargetScene* t, TargetFor(scene.target_pose));
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    FR_RETURN_IF_ERROR(WriteParamsJson(dir / "params.json", scaled_));
    FR_RETURN_IF_ERROR(WriteColmapModel(dir / "colmap", scaled_));
    nlohmann::json j{{"target", "sphere"},
                     {"center_mm", {t->center_mm().x(), t->center_mm().y(), t->center_mm().z()}},
                     {"radius_mm", t->radius_mm()},
                     {"pose", t->pose()}};
    return AtomicWriteFile(dir / "target.json", j.dump(1) + "\n");
  }
  if (scene.board_shot >= 0) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    FR_RETURN_IF_ERROR(WriteParamsJson(dir / "params.json", scaled_));
    nlohmann::json boards = nlohmann::json::object();
    for (const RigCamera& c : scaled_) {
      FR_ASSIGN_OR_RETURN(BoardScene b, BoardFor(c.index, scene.board_shot));
      const Eigen::Matrix3d& R = b.R();
      boards[c.name] = {
          {"center_mm", {b.center_mm().x(), b.center_mm().y(), b.center_mm().z()}},
          {"world_from_board", {{R(0, 0), R(0, 1), R(0, 2)}, {R(1, 0), R(1, 1), R(1, 2)}, {R(2, 0), R(2, 1), R(2, 2)}}},
          {"print_scale", b.print_scale()},
          {"sag_mm", b.sag_mm()}};
    }
    return AtomicWriteFile(dir / "boards.json",
                           nlohmann::json{{"shot", scene.board_shot}, {"boards", boards}}.dump(1) + "\n");
  }
  FR_ASSIGN_OR_RETURN(const Scene3d* s, SceneFor(scene));
  FR_RETURN_IF_ERROR(WriteTruth(*s, *model_, scaled_, dir, TruthOptions{opt_.truth_texture, true}));
  // What each body's photo of this take was exposed with (the shot's flicker included).
  nlohmann::json cams = nlohmann::json::object();
  for (size_t c = 0; c < scaled_.size(); ++c) {
    const BodyPhotometry& b = bodies_[c];
    const double exposure = shot_options(static_cast<int>(c), scene).exposure;
    cams[std::to_string(c)] = {{"body_exposure", b.exposure}, {"shot_flicker", exposure / b.exposure}, {"exposure", exposure},
                               {"white_balance", {b.white_balance.x(), b.white_balance.y(), b.white_balance.z()}}};
  }
  nlohmann::json lights = nlohmann::json::array();
  for (const Light& l : s->renderer().lighting().lights) {
    lights.push_back({{"direction", {l.direction.x(), l.direction.y(), l.direction.z()}}, {"intensity", l.intensity}});
  }
  nlohmann::json j{{"model", "linear I_c = exposure_c * white_balance_c (x) radiance; see hw_sim/rig/photometry.h"},
                   {"cameras", cams}, {"ambient", s->renderer().lighting().ambient}, {"lights", lights}};
  return AtomicWriteFile(dir / "photometry.json", j.dump(1) + "\n");
}

Result<std::string> CameraJpeg(const Image8& img, const std::string& model, const std::string& serial,
                               const std::string& exif_time, int quality) {
  FR_ASSIGN_OR_RETURN(std::string jpeg, EncodeJpegRgb(img.rgb, img.width, img.height, quality));
  ExifInfo exif{"Canon", model, exif_time, serial, "000"};
  return InsertAfterSoi(jpeg, BuildExifApp1(exif));
}

Image8 ContactSheet(const std::vector<Image8>& views, int cols, int cell_w) {
  Image8 out;
  if (views.empty()) return out;
  int cell_h = 0;
  for (const auto& v : views) cell_h = std::max(cell_h, cell_w * v.height / std::max(1, v.width));
  int rows = (static_cast<int>(views.size()) + cols - 1) / cols;
  out.width = cols * cell_w;
  out.height = rows * cell_h;
  out.rgb.assign(static_cast<size_t>(out.width) * out.height * 3, 16);
  for (size_t k = 0; k < views.size(); ++k) {
    const Image8& v = views[k];
    int ox = static_cast<int>(k % cols) * cell_w, oy = static_cast<int>(k / cols) * cell_h;
    int h = cell_w * v.height / std::max(1, v.width);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < cell_w; ++x) {
        // Box filter over the source footprint.
        int x0 = x * v.width / cell_w, x1 = std::max(x0 + 1, (x + 1) * v.width / cell_w);
        int y0 = y * v.height / h, y1 = std::max(y0 + 1, (y + 1) * v.height / h);
        int sum[3] = {0, 0, 0}, n = 0;
        for (int yy = y0; yy < y1; ++yy)
          for (int xx = x0; xx < x1; ++xx, ++n)
            for (int c = 0; c < 3; ++c) sum[c] += v.rgb[(static_cast<size_t>(yy) * v.width + xx) * 3 + c];
        for (int c = 0; c < 3; ++c) out.rgb[(static_cast<size_t>(oy + y) * out.width + ox + x) * 3 + c] = static_cast<uint8_t>(sum[c] / n);
      }
    }
  }
  return out;
}

}  // namespace facerig::sim
