// What makes a simulated face more than a point in the ICT model: per-subject shape that the 100
// identity modes cannot express, and how each subject performs each expression in each take. This is
// hw_sim's private generator; recon must not read it (it links no hw_sim library, see
// tests/truth_boundary_test.sh), so registration has to cope with it the way it copes with a real face.
//
// Identity (MakeAnatomy, per subject seed):
//   - coefficients: heavy-tailed, c_i = z_i / sqrt(chi2_6 / 6) (Student t, 6 dof: variance 1.5,
//     kurtosis 6, |c_i| <= 4.5): proportions beyond the modes' N(0, 1), which registration's prior assumes;
//   - an out-of-model displacement field D(x) on the skin, x the rest position (generic ICT neutral,
//     mm): a sum of Gaussian bumps  D(x) = sum_k exp(-|x - c_k|^2 / (2 r_k^2)) (a_k n(x) + t_k),
//     n the rest normal, t_k tangential:
//       * 24 random bumps on the face, r 8..25 mm, a ~ N(0, 0.8) mm, |t| ~ 0.25 mm;
//       * features at the generic landmarks, each side drawn on its own (asymmetry): nose tip
//         (r 9 mm, a sd 1.2 mm), alae (r 6, sd 0.8, widening along x), upper and lower lip (r 8,
//         sd 0.8), chin (r 14, sd 1.2), upper eyelids (r 6, sd 0.4), cheekbones (r 18, sd 1.0), ears
//         (r 22, sd 2.0), nose deviation (tangential x shift at the tip, sd 0.6 mm).
//     Amplitudes: a 100-component linear face model leaves roughly 1-2 mm rms on held-out real scans
//     (the compactness / generalisation curves of published 3DMMs, e.g. the Basel model and LSFM), and
//     the trial of a real cropped scan ended with landmark vertices 2.4 mm from annotation; the
//     sum above gives 1-2 mm rms over the face with local maxima of 3-5 mm.
//   - soft tissue: each blendshape moves the skin by its own regional factor
//     (1 + g_j(x)), g_j three bumps (r 15..35 mm, sd 0.3), clamped to [0.4, 1.8].
// Performance (MakePerformance, per subject, expression and take):
//   - requested weights w'_j = clamp(s_e w_j (1 + N(0, 0.08)) + N(0, 0.03), 0, 1) (s_e the subject's
//     intensity, EffectiveWeights), plus 3 unrequested activations U(0, 0.12) (U(0, 0.04) for
//     neutral);
//   - asymmetric performance: every blendshape's offsets scaled by 1 + alpha tanh(x / 25 mm),
//     alpha ~ N(0, 0.12) per take;
//   - correctives for co-activated shapes: for each pair j < k with w'_j, w'_k > 0.15, a bump of
//     w'_j w'_k a_jk along the rest normal (r 10 mm, a_jk ~ N(0, 1.0) mm) where the pair moves most;
//   - head pose: yaw U(-15, 15) deg, pitch and roll U(-10, 10) deg about the rig target, translation
//     U(-30, 30) mm per axis (a subject seated in a head rest between takes).
// Every part can be turned off (RealismOptions) for tests of fitting machinery on in-span faces; the
// defaults are all on.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <map>
#include <string>
#include <vector>

#include "common/ict/ict_model.h"
#include "hw_sim/face/subject.h"

namespace facerig::sim {

struct Bump {
  Eigen::Vector3d centre;  // rest position, mm (generic neutral frame)
  double radius_mm = 10;
  double normal_mm = 0;                                  // along the rest normal
  Eigen::Vector3d tangent_mm = Eigen::Vector3d::Zero();  // added as is (projected at evaluation)
};

// Sum of Gaussian bumps at rest positions P (#P by 3, mm) with unit rest normals N (#P by 3): #P by 3, mm.
Eigen::MatrixXd EvaluateBumps(const std::vector<Bump>& bumps, const Eigen::MatrixXd& P, const Eigen::MatrixXd& N);

struct Anatomy {
  std::vector<Bump> shape;                          // D(x)
  std::map<std::string, std::vector<Bump>> tissue;  // per blendshape: g_j (normal_mm = gain)
};

// The generic neutral in mm (#V by 3) and its vertex normals: the rest frame of every field here.
struct RestFrame {
  Eigen::MatrixXd V;  // mm
  Eigen::MatrixXd N;  // unit
};
RestFrame MakeRestFrame(const IctModel& model);

Anatomy MakeAnatomy(const IctModel& model, const RestFrame& rest, const Subject& subject);

struct Performance {
  std::map<std::string, double> weights;            // what the face did (blendshape -> weight in [0, 1])
  double asymmetry = 0;                             // alpha
  std::vector<Bump> correctives;                    // already scaled by the pair's weights
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // head pose: X_world = R (X - pivot) + pivot + t
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d pivot = Eigen::Vector3d::Zero();
};

// `take` numbers the captures of (subject, expression): a retake is performed anew.
Performance MakePerformance(const IctModel& model, const RestFrame& rest, const Subject& subject,
                            const ExpressionDef* expression, uint64_t take, const RealismOptions& options);

}  // namespace facerig::sim
