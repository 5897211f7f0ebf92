// The bilinear face model (FaceScape, after Vlasic et al. 2005 and FaceWarehouse): the subjects'
// rigged blendshapes as a tensor, compressed by Tucker decomposition along the identity mode.
//
// Tensor T, millimetres, template frame, three modes in this order:
//   mode 1  vertex coordinate i = 3v + c  (3V, V = 11,248 template vertices, c = x, y, z)
//   mode 2  expression e = 0..51           (rig order, recon/rig/blendshapes.h; absolute shapes B_e)
//   mode 3  identity n = 0..N-1            (subjects, in the order they were added)
// Identity unfolding X (N by M, M = 52 * 3V): row n is subject n's shapes flattened with column
// j = e * 3V + i (the rig file's "shapes" array as stored).
// Decomposition (HOSVD on the identity mode, all 52 expressions kept, so the expression factor is
// the identity):
//   G = X X^T (N by N, the identity Gram),  G = U diag(lambda) U^T (lambda descending),
//   U_K = U's first K columns (K = the identity rank, <= N; signs fixed so that each column's
//   largest-magnitude entry is positive),  core C = X^T U_K (M by K)
//   T ~ C x3 U_K:  subject n's shape e is  B_e(n) = C_e u_n,  u_n = U_K[n, :]^T (its identity weights)
// and any identity w (K) in any expression weights x (52, FaceScape's residual form: x_0 = 1,
// x_e = blendshape weight) gives  V(w, x) = C_0 w + sum_{e>0} x_e (C_e - C_0) w.
// Priors: id_mean, id_var = mean and variance of the rows of U_K (the subjects' identity weights).
//
// Memory: X is never held. G is accumulated over column chunks (N by chunk at a time, from a
// ShapeSource) and C is produced chunk by chunk, so the peak is C (M by K floats: 4.9 GiB at
// FaceScape's full scale, 26,317 vertices x 52 x K = 300) plus one chunk of N rows.
// Incremental update: a new subject adds a row and column to G (its inner products with every
// subject, one streamed pass); then the eigen-decomposition and the core are redone. Rebuilding from
// the same subjects gives the same model up to floating-point summation order (tested).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/bilinear/colour_model.h"

namespace facerig::recon {

constexpr int kModelExpressions = 52;

// Rows of the identity unfolding, streamed.
class ShapeSource {
 public:
  virtual ~ShapeSource() = default;
  virtual int subjects() const = 0;
  virtual int64_t row_length() const = 0;  // M = 52 * 3V
  // Elements [first, first + count) of subject n's row (mm).
  virtual Status Read(int n, int64_t first, int64_t count, double* out) const = 0;
  virtual std::string SubjectId(int n) const = 0;
  // What identifies subject n's data (a rig file's payload SHA-256; empty when not from a file).
  virtual std::string Fingerprint(int /*n*/) const { return ""; }
  // Subject n's skin colours (3V, 0-255 sRGB, RGB; colour_model.h) and per-vertex validity (V), or
  // false when it has none.
  virtual Result<bool> Colour(int /*n*/, Eigen::VectorXf* /*rgb*/, std::vector<int32_t>* /*valid*/) const {
    return false;
  }
};

// Rig files written by `recon rig` (recon/rig/rig_io.h), one per subject, read by range.
Result<std::unique_ptr<ShapeSource>> RigFileSource(const std::vector<std::filesystem::path>& rigs);
// An in-memory N by M matrix (tests, synthetic tensors).
std::unique_ptr<ShapeSource> MatrixSource(Eigen::MatrixXd X, std::vector<std::string> ids = {});
// Rows made on demand by `row(n, first, count, out)` (the full-scale benchmark's synthetic tensor).
std::unique_ptr<ShapeSource> FunctionSource(int subjects, int64_t row_length,
                                            std::function<void(int, int64_t, int64_t, double*)> row);

struct ModelOptions {
  int identity_rank = 50;                  // K, clipped to the subject count
  int64_t chunk = 1 << 16;                 // columns of X per pass step (memory: N * chunk doubles)
  int64_t cache_bytes = int64_t{4} << 30;  // X is kept from the Gram pass for the core pass when its
                                           // N * M doubles fit in this (one read of the rigs, not two)
  int threads = 0;                         // 0 = all cores
  int colour_rank = 50;                    // colour components kept (clipped to colour subjects - 1)
  Status Check() const;
};

struct BilinearModel {
  int vertices = 0;                   // V
  std::vector<std::string> subjects;  // N ids, identity-mode order
  Eigen::MatrixXd gram;               // N by N, mm^2
  Eigen::VectorXd eigenvalues;        // N, descending, mm^2
  Eigen::MatrixXd identity;           // U_K, N by K
  Eigen::VectorXd id_mean, id_var;    // K
  Eigen::MatrixXf core;               // C, M by K (row j = e * 3V + i), mm
  ColourModel colour;                 // the skin-colour PCA (colour_model.h); empty without colours

  int rank() const { return static_cast<int>(identity.cols()); }
  int64_t row_length() const { return static_cast<int64_t>(kModelExpressions) * 3 * vertices; }
  // Shape e of identity w (K), #V by 3 mm.
  Eigen::MatrixXd Shape(const Eigen::VectorXd& w, int e) const;
  // V(w, x) with x in the residual form (52, x_0 = 1), #V by 3 mm.
  Eigen::MatrixXd Evaluate(const Eigen::VectorXd& w, const Eigen::VectorXd& x) const;
  // Fraction of sum(lambda) that the first K eigenvalues hold.
  double Explained() const;
};

// From scratch: Gram pass, eigen-decomposition, core pass (a subject given twice is kAlreadyExists).
// `progress(stage, done, total)` optional.
using ModelProgress = std::function<void(const std::string&, int64_t, int64_t)>;
Result<BilinearModel> BuildModel(const ShapeSource& source, const ModelOptions& options,
                                 const ModelProgress& progress = {});
// `source` holds the model's subjects (same order) followed by the new ones; only the new Gram rows
// are computed.
Result<BilinearModel> UpdateModel(const BilinearModel& model, const ShapeSource& source, const ModelOptions& options,
                                  const ModelProgress& progress = {});

// Subject n's reconstruction from the model (#V by 3 mm, expression e) against its rig row.
Result<double> ReconstructionRmsMm(const BilinearModel& model, const ShapeSource& source, int n);

// Model files (common/fs/array_file, checksummed): "core" f4 [52, 3V, K], "gram", "eigenvalues",
// "identity", "id_mean", "id_var" f8; with a colour model also "colour_mean" f8 [3V, 1],
// "colour_basis" f4 [3V, Kc], "colour_sd" f8 [Kc, 1], "colour_weights" f8 [Nc, Kc],
// "colour_subjects" i4 [Nc, 1]; meta: format "facerig-bilinear", subjects, vertices, rank, colour
// rank, mode order, units.
Status WriteModelFile(const std::filesystem::path& path, const BilinearModel& model);
Result<BilinearModel> ReadModelFile(const std::filesystem::path& path);

}  // namespace facerig::recon
