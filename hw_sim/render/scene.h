// One subject in one expression, ready to render and to write as ground truth: the ICT-topology base
// mesh, the detailed (subdivided + displaced) skin, eyeballs and mouth socket for the renderer, the
// detail and albedo fields, and the 68 landmarks on the detailed surface.
//
// Skin shading: albedo and specular from AlbedoField, the detail layer's gradient tilting the normal
// of the surface before detail (renderer.h), under the rig's four heads at this take's output.
// What cameras see: the detailed skin (ICT vertices 0..11247), the eyeballs (base resolution, a
// simple sclera/iris/pupil albedo, no detail) and the mouth socket (dark, base resolution). Teeth,
// gums and tongue are not rendered (masked by the socket).
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "hw_sim/face/albedo.h"
#include "hw_sim/face/dense_mesh.h"
#include "hw_sim/face/skin.h"
#include "hw_sim/face/subject.h"
#include "common/camera/camera_model.h"
#include "hw_sim/rig/photometry.h"
#include "hw_sim/render/renderer.h"

namespace facerig::sim {

struct SceneOptions {
  SceneOptions(int subdivision_levels = 2) : levels(subdivision_levels) {}  // NOLINT: SceneOptions{levels}
  int levels = 2;         // subdivision levels of the skin (4 = full setting, ~2.9 M vertices)
  uint64_t take = 0;      // which take of (subject, expression): pose and performance differ per take
  RealismOptions realism; // hw_sim/face/anatomy.h; all on by default
  PhotometryOptions photometry;  // the flash heads' output per take (photometry.h)
};

class Scene3d {
 public:
  Scene3d(const IctModel& model, Subject subject, const ExpressionDef* expression, const SceneOptions& options);

  const Subject& subject() const { return subject_; }
  const std::string& expression() const { return expression_; }
  // The blendshape weights the subject performed in this take (not the protocol's nominal ones).
  const std::map<std::string, double>& weights() const { return weights_; }
  uint64_t take() const { return take_; }
  // Head pose of the take: X_world = R (X - RigTarget) + RigTarget + t.
  const Eigen::Matrix3d& pose_R() const { return pose_R_; }
  const Eigen::Vector3d& pose_t() const { return pose_t_; }
  const Eigen::MatrixXd& base_mm() const { return base_; }   // #V by 3, ICT topology
  const DenseMesh& dense() const { return dense_; }
  const RenderMesh& render_mesh() const { return mesh_; }
  const DetailField& detail() const { return *detail_; }
  const AlbedoField& albedo() const { return *albedo_; }
  const Renderer& renderer() const { return *renderer_; }
  // The 68 landmarks on the detailed surface, #68 by 3, mm.
  const Eigen::MatrixXd& landmarks_mm() const { return landmarks_; }

 private:
  const IctModel& model_;
  Subject subject_;
  std::string expression_;
  std::map<std::string, double> weights_;
  uint64_t take_ = 0;
  Eigen::Matrix3d pose_R_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d pose_t_ = Eigen::Vector3d::Zero();
  Eigen::MatrixXd base_;
  DenseMesh dense_;
  RenderMesh mesh_;
  std::unique_ptr<DetailField> detail_;
  std::unique_ptr<AlbedoField> albedo_;
  std::unique_ptr<Renderer> renderer_;
  Eigen::MatrixXd landmarks_;
};

// The centre the rig cameras aim at: the centroid of the generic neutral face region, mm (the head
// pose pivot too).
Eigen::Vector3d RigTarget(const IctModel& model);

struct TruthOptions {
  int texture_size = 1024;   // displacement and albedo maps (4096 at the full setting)
  bool dense_ply = true;
};

// Writes a capture's ground truth into `dir` (layout in README 'Ground truth'):
//   mesh_base.obj  mesh_dense.ply  landmarks3d.json  landmarks2d.json  displacement.png (+ .json with
//   scale/offset in mm)  albedo.png  params.json  colmap/{cameras,images,points3D}.txt  truth.json
//   ICT-FaceKit-LICENSE.txt
// `cams` are the cameras at the scale of the images (their pixel frame is what landmarks2d uses).
Status WriteTruth(const Scene3d& scene, const IctModel& model, const std::vector<RigCamera>& cams,
                  const std::filesystem::path& dir, const TruthOptions& options);

// Landmark pixels per view: (u, v, visible) with visibility by the view's depth map (within 1 mm).
std::vector<std::array<double, 3>> ProjectLandmarks(const Scene3d& scene, const RigCamera& cam, const DepthMap* depth);

}  // namespace facerig::sim
