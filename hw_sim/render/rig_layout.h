// The simulated rig's camera layout (FaceScape-like), for hw_sim.
#pragma once

#include <Eigen/Core>

#include <vector>

#include "common/camera/camera_model.h"
#include "common/rig/rig_spec.h"

namespace facerig::sim {

// The FaceScape-like layout of `rig`'s 68 cameras around a head centred at `target_mm` (world, mm;
// the face looks along +z, +y up): frontal bodies (F..) in 3 rows x 10 over +-50 deg azimuth at 1 m,
// side bodies (S..) in 2 rows over 55..120 deg to either side at 1.1 m. Lenses: 85 mm on the 36 mm
// full-frame bodies, 50 mm on the 22.3 mm APS-C bodies; seeded small principal-point offsets and
// distortion. Full resolution (scale 1); use Scaled() for test images.
std::vector<RigCamera> MakeRigCameras(const RigSpec& rig, const Eigen::Vector3d& target_mm, uint64_t seed = 1);

}  // namespace facerig::sim
