// Example-based facial rigging (Li, Weise and Pauly, SIGGRAPH 2010): a subject's 52 blendshapes and the
// weights of its captured expressions, from its registered TU meshes of the 20 protocol expressions.
//
// Frames. All meshes are in template topology (#V by 3 mm, V = 11,248, F the template's triangles).
// For triangle t, E_t(X) = [x1 - x0, x2 - x0] (3 by 2), the gradient form of a deformation gradient
// (recon/transfer: Sumner's normal column is implied by the two edges). Expressions are first
// aligned rigidly to the neutral on the template's stable vertices (skin that no generic blendshape
// moves by more than `stable_max_mm`), and the neutral to the template (rigid, no scale, every skin
// vertex), so the rig is in the template's frame.
//
// Unknowns: blendshape deltas in edge form X_i,t = E_t(B_i) - E_t(B_0) (i = 1..51, B_0 = the captured
// neutral S_0) and weights alpha_j in [0, 1]^51 for the captured expressions j = 1..m (m = 19).
// Data: R_j,t = E_t(S_j) - E_t(S_0). Prior: the generic blendshapes carried onto the subject by
// deformation transfer, B*_i, with X*_i,t = E_t(B*_i) - E_t(B_0).
//
// Blendshape step (alpha fixed), per triangle t, independently:
//   min_X  sum_j |R_j,t - sum_i alpha_ij X_i,t|_F^2 + beta sum_i w_i,t |X_i,t - X*_i,t|_F^2
//   w_i,t = ((1 + m_i,t) / (kappa + m_i,t))^2,  m_i,t = |E_t(d_i)|_F / (m_ref |E_t(G_0)|_F)
// (Li et al.'s weights: triangles the generic shape i leaves alone, m ~ 0, keep the transferred
// shape with weight ~1/kappa^2; those it moves follow the data). Normal equations (51 by 51 per
// triangle):  (A A^T + beta W_t) X_t = A R_t + beta W_t X*_t,  A = [alpha_ij] (51 by m). Then each
// B_i is integrated from its edges by one Poisson solve, K = G^T Area G + eps I factorised once per
// subject (EdgePoisson) and reused for the 51 shapes of every iteration.
// Weight step (blendshapes fixed), per expression j, bounded to [0, 1] with Ceres:
//   min_alpha  (1/n) sum_{v in face} |S_j(v) - B_0(v) - sum_i alpha_i d_i(v)|^2 + gamma |alpha - alpha_hat_j|^2
// (d_i = B_i - B_0, n the face's vertex count, alpha_hat the protocol's nominal weights, gamma in mm^2
// per unit weight^2), solved as its exact quadratic form: residual L^T alpha - L^-1 g with
// L L^T = D^T D / n + gamma I.
// The prior B*_i: the generic shape carried onto the subject either by deformation transfer (B*_i =
// DT(G_0 + g_i), the generic's deformation gradients on the subject's triangles) or as the generic's
// own offsets (B*_i = B_0 + g_i, ICT's additive convention). `prior = kBest` (default) makes both and
// keeps the one that explains the captures better before any shape is fitted to them: each prior's
// 51 shapes, with each expression's weights fitted (the weight step below, at gamma), reproduce the
// captures with a mean face residual; the lower wins (registration's expression basis is chosen the
// same way, register.h). On a dev subject deformation transfer alone was 0.205 mm from the subject's
// own shapes, the offsets 0.130.
// Order: a blendshape step at alpha = alpha_hat, then `iterations` rounds of (weight step, blendshape
// step) with beta and gamma multiplied by `schedule` after each weight step (the data are trusted
// more as the weights settle; beta no lower than `beta_floor`), then a last weight step for the final
// blendshapes.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/rig/blendshapes.h"
#include "recon/template/template.h"

namespace facerig::recon {

enum class RigPrior { kBest, kTransfer, kAdditive };
const char* RigPriorName(RigPrior p);  // "best", "transfer", "additive"

struct RigOptions {
  int iterations = 4;          // weight/blendshape alternations (after the first blendshape step)
  double beta = 0.1;           // blendshape prior weight relative to one expression's data (unitless)
  double gamma_mm2 = 5.0;      // weight prior, mm^2 of mean squared vertex residual per unit weight^2
  double schedule = 0.5;       // beta and gamma are multiplied by this after each iteration (0, 1]
  // beta is not scheduled below this: the takes' own noise (asymmetry, unasked activations) is not
  // averaged away in the shapes one or two takes exercise, and the prior keeps its share there. On dev
  // subjects 1411-1413 (additive prior) the exercised shapes were 0.140 mm from the subject's own with
  // 0.1, 0.163 with the full schedule (beta 0.006 at the end), 0.133 at 0.3 (worst capture residual
  // 0.146 / 0.130 / 0.194 mm against the 0.3 mm bar).
  double beta_floor = 0.1;
  double kappa = 0.1;          // Li et al.'s kappa (unitless)
  double m_ref = 0.05;         // relative edge change that counts as "moved" (unitless)
  double stable_max_mm = 0.2;  // stable vertices for rigid alignment: no generic shape moves them more
  bool align = true;           // align expressions to the neutral and the neutral to the template
  RigPrior prior = RigPrior::kBest;  // the generic shapes on the subject: transfer, additive, or the better
  int threads = 0;             // 0 = all cores
  Status Check() const;
};

struct RigExpression {
  std::string name;   // protocol name ("neutral", "smile", ...)
  Eigen::MatrixXd V;  // #V by 3 mm, template topology (a TU mesh's vertices)
};

struct RigResult {
  Eigen::MatrixXd neutral;               // B_0, #V by 3 mm, template frame
  std::vector<Eigen::MatrixXd> delta;    // d_1..d_51, each #V by 3 mm
  std::vector<std::string> expressions;  // the captured non-neutral expressions, input order
  Eigen::MatrixXd weights;               // #expressions by 51, in [0, 1]
  Eigen::MatrixXd nominal;               // alpha_hat, same shape
  std::vector<double> residual_mm;       // per expression: face mean |S_j - (B_0 + D alpha_j)|
  std::vector<double> residual_max_mm;   // per expression: face max
  std::vector<double> align_rms_mm;      // per expression: rms on the stable vertices after alignment
  int stable_vertices = 0;
  double seconds = 0;
  RigPrior prior = RigPrior::kTransfer;  // the prior used (kTransfer or kAdditive)
  // Mean over expressions of the face-mean residual of each prior's shapes with fitted weights (mm;
  // NaN when that prior was not made).
  double prior_residual_transfer_mm = 0, prior_residual_additive_mm = 0;
  // The subject's skin colour per vertex, from its neutral texture map (recon/texture/vertex_colour.h;
  // not made by RigSubject: `recon rig` adds it). Empty when there was no texture.
  Eigen::MatrixXf colour_rgb;         // #V by 3, 0-255 in the texture's encoding (sRGB), RGB
  std::vector<int32_t> colour_valid;  // #V, 1 where the texture had the vertex
  // The rig's shape i (0..51) as #V by 3 mm.
  Eigen::MatrixXd Shape(int i) const { return i == 0 ? neutral : Eigen::MatrixXd(neutral + delta[i - 1]); }
  // B_0 + sum_i w_i d_i for 51 weights.
  Eigen::MatrixXd Evaluate(const Eigen::VectorXd& w) const;
};

// `expressions` must hold the neutral and at least one other protocol expression, each once, all of
// the template's vertex count; `nominal` is ProtocolRigWeights of the non-neutral names in input order.
Result<RigResult> RigSubject(const Template& tmpl, const GenericRig& generic,
                             const std::vector<RigExpression>& expressions, const Eigen::MatrixXd& nominal,
                             const RigOptions& options = {});

// The stable vertices of the generic rig (skin no generic blendshape moves by more than max_mm).
std::vector<int> StableVertices(const Template& tmpl, const GenericRig& generic, double max_mm);

}  // namespace facerig::recon
