// One take of one subject: the surfaces the cameras see and the truth that goes with them. Scene3d
// (hw_sim/render) renders it; recon's test scans (recon/testing) are made from it, so tests and the
// simulated rig share one generator.
//
//   base (ICT topology, mm):  10 * (neutral + sum_i c_i id_i + sum_j w'_j f_j(x) blend_j) + correctives
//       f_j(x) = clamp(1 + g_j(x), 0.4, 1.8) (1 + alpha tanh(x_x / 25 mm))      (anatomy.h)
//   skin:  Loop^levels(base) + D(rest) along the subdivided rest surface, then the detail field along
//          the normal (dense_mesh.h); base's skin vertices are where the ICT vertices land on it
//   eyeballs move rigidly with the mean of D over them; the mouth socket takes D per vertex
//   everything posed: X_world = R (X - pivot) + pivot + t, pivot = the generic face's centroid.
#pragma once

#include <Eigen/Core>
#include <map>
#include <string>

#include "hw_sim/face/anatomy.h"
#include "hw_sim/face/dense_mesh.h"
#include "hw_sim/face/detail.h"

namespace facerig::sim {

struct Skin {
  Performance performance;    // weights performed, pose
  Eigen::MatrixXd base;       // #V by 3, mm, world frame
  DenseMesh dense;            // detailed skin, world frame
  Eigen::MatrixXd landmarks;  // #68 by 3 on the detailed surface, mm
};

// The generic face's centroid (ICT face region, mm): the rig's aim point and the head-pose pivot.
Eigen::Vector3d FaceCentroidMm(const IctModel& model);

// The subject's neutral before pose, out-of-model shape and detail (what DetailField's UV scale uses).
Eigen::MatrixXd NeutralBaseMm(const IctModel& model, const Subject& subject);

Skin BuildSkin(const IctModel& model, const Subject& subject, const ExpressionDef* expression, uint64_t take,
               int levels, const DetailField& detail, const RealismOptions& options);

// The same for a given performance (weights, asymmetry, correctives, pose). With exactly one weight
// of 1 and nothing else, its base is the subject's own blendshape: the truth that rigging
// (recon/rig) is evaluated against.
Skin BuildSkinPerformed(const IctModel& model, const Subject& subject, const Performance& performance, int levels,
                        const DetailField& detail, const RealismOptions& options);

}  // namespace facerig::sim
