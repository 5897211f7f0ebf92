// The simulated rig's cameras: the rig's nominal design (config/rig.json) as mounted, i.e. with the
// mounting tolerance real rigs have, which only calibration from images can measure.
#pragma once

#include <Eigen/Core>
#include <map>
#include <string>
#include <vector>

#include "common/camera/camera_model.h"
#include "common/rig/rig_spec.h"

namespace facerig::sim {

// How far a mounted camera is from its design (each a Gaussian sd; private to hw_sim). The issue's
// figures for mounted DSLR rigs: a few mm and about 1 deg of mounting tolerance, focal length within
// +-1 % of the marked one (2 sd), a principal point off centre by a fraction of a percent, and the
// lens's own radial/tangential distortion.
struct MountingTolerance {
  double position_mm = 2.0;           // per axis: |offset| averages 3.2 mm
  double rotation_deg = 0.6;          // per axis: about 1 deg in all
  double focal_fraction = 0.005;      // +-1 % at 2 sd
  double principal_fraction = 0.002;  // of the image width / height
  double k1 = 0.02, k2 = 0.05, p = 2e-4;
};

// A camera knocked out of place after the rig was calibrated (a fault to detect).
struct CameraDisplacement {
  Eigen::Vector3d shift_mm = Eigen::Vector3d::Zero();    // of the centre, world
  Eigen::Vector3d rotate_deg = Eigen::Vector3d::Zero();  // about the camera's own x, y, z axes
};

// The design of `rig` around the design aim point: the cameras' `nominal` poses from the rig file, or,
// for a rig file without them, the FaceScape-like layout (frontal bodies F.. in 3 rows x 10 over +-50
// deg azimuth at 1 m, side bodies S.. in 2 rows over 55..120 deg to either side at 1.1 m, all aimed at
// `target_mm`; the face looks along +z, +y up). Intrinsics are the models' nominal lenses (85 mm on the
// 36 mm full-frame bodies, 50 mm on the 22.3 mm APS-C bodies when the file gives none), centred, no
// distortion. Full resolution.
std::vector<RigCamera> NominalRigCameras(const RigSpec& rig, const Eigen::Vector3d& target_mm);

// The true cameras of the simulated rig: the design with seeded mounting tolerance, then the
// displacements of `moved` (by position name). Full resolution (scale 1); use Scaled() for test images.
std::vector<RigCamera> MakeRigCameras(const RigSpec& rig, const Eigen::Vector3d& target_mm, uint64_t seed = 1,
                                      const MountingTolerance& tolerance = {},
                                      const std::map<std::string, CameraDisplacement>& moved = {});

// Applies a displacement to a camera (centre shifted in the world, then rotated about its own axes).
void Displace(const CameraDisplacement& d, RigCamera* cam);

}  // namespace facerig::sim
