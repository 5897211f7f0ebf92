// The bilinear model's colour part: a PCA of the subjects' per-vertex skin colours (FaceScape's
// vertex-colour model, `color_bm_mean` + `color_bm_core` vc), over the subjects whose rigs carry
// colours (recon/rig/rig_io.h; from each subject's neutral texture map).
//
// Data: subject n's colours x_n (3V, element 3v + c; 0-255 in the textures' encoding, sRGB; RGB
// order) and per vertex whether its texture had it. A missing vertex is imputed with the mean over
// the subjects that have it; a vertex no subject has gets mid-grey (128) and is counted in
// `vertices_unseen`. With X the Nc by 3V matrix of rows x_n - mean:
//   G = X X^T = U diag(lambda) U^T (lambda descending),
//   K = min(colour_rank, Nc - 1, #{lambda_k > 1e-12 lambda_1}),
//   b_k = X^T u_k / sqrt(lambda_k) (unit 3V-vectors, orthogonal),  sd_k = sqrt(lambda_k / (Nc - 1)),
//   basis column k = sd_k b_k, so that the coefficients have unit variance over the subjects:
//   colour(w) = mean + basis w;  subject n's coefficients w_n = sqrt(Nc - 1) U[n, 0..K)
//   (colour(w_n) = x_n, imputed, when K = Nc - 1).
// It is small (Nc by 3V), so every model update recomputes it from all subjects' rigs: an update and
// a rebuild give the same colour model.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

class ShapeSource;

struct ColourModel {
  std::vector<int> subjects;  // Nc indices into the model's subjects (those with colours), ascending
  Eigen::VectorXd mean;       // 3V, 0-255 sRGB, RGB (empty: no subject had colours)
  Eigen::MatrixXf basis;      // 3V by K: unit components times their sd (0-255 per unit coefficient)
  Eigen::VectorXd sd;         // K, 0-255
  Eigen::MatrixXd weights;    // Nc by K, each colour subject's coefficients
  int vertices_unseen = 0;    // vertices no subject's texture had (mean 128 there)

  bool empty() const { return mean.size() == 0; }
  int rank() const { return static_cast<int>(basis.cols()); }
  // mean + basis w, 3V.
  Eigen::VectorXd Evaluate(const Eigen::VectorXd& w) const;
};

// From every subject of `source` that has colours (none: an empty model, not an error).
Result<ColourModel> BuildColourModel(const ShapeSource& source, int colour_rank);

}  // namespace facerig::recon
