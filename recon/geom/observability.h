// Which vertices of a surface a capture could have measured.
// A scanner measures only what its cameras see. Where no two of them do (a template's nostril interior,
// the junction of closed lips, the fold of an eye's inner corner), multi-view stereo leaves a hole or
// closes it with a smooth cap (Poisson over the nostrils, a bridge between the lips), and structured
// light does the same; a correspondence there is with the cap, not with the skin, and a fit pulled
// onto it is wrong by the cap's depth (issues #13 / #15).
//
// Vertex i of (V #V by 3 mm, F #F by 3) is seen from viewpoint v when it faces it,
//   n_i . u_iv >= cos(max_angle_deg),   u_iv the unit direction from x_i towards v,
// with n_i the area-weighted vertex normal, and the ray x_i + offset_mm n_i + t u_iv towards v meets no
// triangle of (V, F) before v (self-occlusion: the nose hides its nostrils, the lips their junction).
// A viewpoint is a camera centre (mm, V's frame) or a direction at infinity (unit, V's frame). The vertex
// is observed when at least min_views viewpoints see it (stereo needs two).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

struct ObservabilityOptions {
  int min_views = 2;          // viewpoints that must see a vertex (multi-view stereo needs 2); 0 = every
                              // vertex counts as observed
  double max_angle_deg = 75;  // a view more oblique than this (angle between the normal and the view
                              // direction, degrees) does not see the vertex: stereo matching fails at
                              // grazing incidence
  double offset_mm = 0.1;     // the rays start this far above the surface, off its own triangles (mm)
  Status Check() const;
};

struct Viewpoints {
  std::vector<Eigen::Vector3d> centres_mm;  // camera centres, mm, in V's frame
  std::vector<Eigen::Vector3d> directions;  // unit directions towards viewpoints at infinity, V's frame
  bool empty() const { return centres_mm.empty() && directions.empty(); }
};

// A generic capture for when the cameras are not known: directions around a face that looks along +z
// with +y up (the template's frame), yaw -90..90 degrees every 15 and elevation -15, 0 and 15 (39
// directions; face-capture rigs cover about this, FaceScape's 68 cameras yaw -120..120 and elevation
// -15..20). `R` carries them into another frame (the scan's: R of template -> scan).
Viewpoints FrontalViewpoints(const Eigen::Matrix3d& R = Eigen::Matrix3d::Identity());

// #V: 1 where vertex i is observed (above), for the vertices in `which` (empty = all); the others are 1.
Result<std::vector<char>> ObservedVertices(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Viewpoints& views,
                                           const ObservabilityOptions& options, const std::vector<int>& which = {});

}  // namespace facerig::recon
