// Deformation transfer (Sumner and Popovic, SIGGRAPH 2004) between two meshes of one topology: the
// template's expression deformation carried onto a subject's neutral TU mesh.
//
// Per triangle j, the source deformation gradient Q_j (3 by 3) maps the source neutral's frame
// [e1, e2, n] to the deformed one's [e1', e2', n'] (e1 = v1 - v0, e2 = v2 - v0, n = e1 x e2 /
// sqrt|e1 x e2|, Sumner's fourth vertex). The target's deformed vertices x (#n by 3 mm) minimise
//   E(x) = sum_j area_j |[x1 - x0, x2 - x0] - Q_j [t1 - t0, t2 - t0]|_F^2
//        + eps sum_i |x_i - (t_i + s'_i - s_i)|^2
// (t target neutral, s / s' source neutral / deformed). The first term is the gradient form of
// Sumner's energy (the normal column is implied by the two edges); the small anchor term eps removes
// the translation null space and holds parts that do not move. Normal equations K x = b with
// K = G^T A G + eps I (#n by #n, the same for x, y, z): K is factorised once per target, each
// transfer is then a back-substitution.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

// The Poisson solve behind deformation transfer, for any per-triangle target: the vertices x (#n by 3
// mm) minimising
//   E(x) = sum_j area_j |[x1 - x0, x2 - x0] - T_j|_F^2 + eps sum_i |x_i - a_i|^2
// for target edge matrices T_j (3 by 2, stacked as rows 2j and 2j+1 of a #2F by 3 matrix: row 2j is
// T_j's first column transposed) and anchors a (#n by 3). Areas are those of `rest` (#n by 3 mm), the
// normal matrix K = G^T A G + eps I is factorised once in Create and each Solve is a back-substitution
// (example-based rigging solves 51 blendshapes per iteration with one factorisation).
class EdgePoisson {
 public:
  // `excluded` (#F or empty): triangles left out of the sum (area 0), e.g. degenerate in a source.
  static Result<EdgePoisson> Create(const Eigen::MatrixXd& rest, const Eigen::MatrixXi& F, double anchor_weight = 1e-3,
                                    const std::vector<char>& excluded = {});
  EdgePoisson(EdgePoisson&&) noexcept;
  EdgePoisson& operator=(EdgePoisson&&) noexcept;
  ~EdgePoisson();

  // Edge matrices of `V` (#n by 3) in the layout above: #2F by 3.
  Eigen::MatrixXd Edges(const Eigen::MatrixXd& V) const;
  Result<Eigen::MatrixXd> Solve(const Eigen::MatrixXd& target_edges, const Eigen::MatrixXd& anchors) const;
  const Eigen::VectorXd& areas() const;  // #F, mm^2 (0 for degenerate triangles)
  const Eigen::MatrixXi& faces() const;

 private:
  EdgePoisson();
  friend class DeformationTransfer;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class DeformationTransfer {
 public:
  // `source_neutral`, `target_neutral`: #n by 3 mm; `F` #F by 3 shared by both.
  // `anchor_weight`: eps relative to the mean triangle area.
  static Result<DeformationTransfer> Create(const Eigen::MatrixXd& source_neutral,
                                            const Eigen::MatrixXd& target_neutral, const Eigen::MatrixXi& F,
                                            double anchor_weight = 1e-3);
  DeformationTransfer(DeformationTransfer&&) noexcept;
  DeformationTransfer& operator=(DeformationTransfer&&) noexcept;
  ~DeformationTransfer();

  // The target deformed like `source_deformed` (#n by 3 mm) deforms the source neutral.
  Result<Eigen::MatrixXd> Transfer(const Eigen::MatrixXd& source_deformed) const;

 private:
  DeformationTransfer();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facerig::recon
