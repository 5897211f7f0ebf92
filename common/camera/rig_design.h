// The rig's nominal design as cameras: what the rig file says a camera should be (its `nominal` pose,
// its model's marked lens on its sensor), before any calibration. Shared by hw_sim (which mounts the
// design with tolerance) and recon calibrate (which takes the design's frame and initial focal lengths).
#pragma once

#include <Eigen/Core>
#include <optional>

#include "common/camera/camera_model.h"
#include "common/rig/rig_spec.h"

namespace facerig {

// cam_from_world of a camera at `center` looking at `target` without roll: image x along
// z x (0, 1, 0) (world +y up), image y down.
void LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target, RigCamera* cam);

// `spec`'s design camera at full resolution: centred principal point, no distortion, focal length
// CameraModel::NominalFocalPx(); nullopt when the rig file gives no nominal pose or lens for it.
std::optional<RigCamera> DesignCamera(const RigSpec& rig, const CameraSpec& spec);

}  // namespace facerig
