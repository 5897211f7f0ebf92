#include "recon/bilinear/bilinear_model.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "common/base/parallel.h"
#include "common/fs/array_file.h"
#include "recon/rig/blendshapes.h"
#include "recon/rig/rig_io.h"

namespace facerig::recon {

Status ModelOptions::Check() const {
  if (identity_rank < 1) return MakeError(ErrorCode::kInvalidArgument, "model: --identity-rank must be >= 1");
  if (chunk < 1024) return MakeError(ErrorCode::kInvalidArgument, "model: chunk must be >= 1024 columns");
  if (colour_rank < 0) return MakeError(ErrorCode::kInvalidArgument, "model: --colour-rank must be >= 0");
  return OkStatus();
}

namespace {

class RigFiles final : public ShapeSource {
 public:
  std::vector<ArrayFileReader> readers;
  std::vector<std::string> ids;
  int64_t m = 0;
  int subjects() const override { return static_cast<int>(readers.size()); }
  int64_t row_length() const override { return m; }
  Status Read(int n, int64_t first, int64_t count, double* out) const override {
    return readers[n].Read(kRigShapesArray, first, count, out);
  }
  std::string SubjectId(int n) const override { return ids[n]; }
  std::string Fingerprint(int n) const override { return readers[n].payload_sha256(); }
  Result<bool> Colour(int n, Eigen::VectorXf* rgb, std::vector<int32_t>* valid) const override {
    auto shape = readers[n].Shape(kRigColourArray);
    if (!shape.ok()) return false;  // a rig without colours
    const int64_t nv = m / (3 * kRigShapes);
    auto vshape = readers[n].Shape(kRigColourValidArray);
    if (*shape != std::vector<int64_t>{nv, 3} || !vshape.ok() || *vshape != std::vector<int64_t>{nv, 1}) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: colour arrays are not V by 3 and V by 1", ids[n]));
    }
    std::vector<double> buf(static_cast<size_t>(3 * nv));
    FR_RETURN_IF_ERROR(readers[n].Read(kRigColourArray, 0, 3 * nv, buf.data()));
    *rgb = Eigen::Map<Eigen::VectorXd>(buf.data(), 3 * nv).cast<float>();
    buf.resize(static_cast<size_t>(nv));
    FR_RETURN_IF_ERROR(readers[n].Read(kRigColourValidArray, 0, nv, buf.data()));
    valid->assign(buf.begin(), buf.end());
    return true;
  }
};

class Matrix final : public ShapeSource {
 public:
  Eigen::MatrixXd X;
  std::vector<std::string> ids;
  int subjects() const override { return static_cast<int>(X.rows()); }
  int64_t row_length() const override { return X.cols(); }
  Status Read(int n, int64_t first, int64_t count, double* out) const override {
    for (int64_t k = 0; k < count; ++k) out[k] = X(n, first + k);
    return OkStatus();
  }
  std::string SubjectId(int n) const override {
    return n < static_cast<int>(ids.size()) ? ids[n] : fmt::format("S{:04d}", n);
  }
};

class Function final : public ShapeSource {
 public:
  int n = 0;
  int64_t m = 0;
  std::function<void(int, int64_t, int64_t, double*)> fn;
  int subjects() const override { return n; }
  int64_t row_length() const override { return m; }
  Status Read(int k, int64_t first, int64_t count, double* out) const override {
    fn(k, first, count, out);
    return OkStatus();
  }
  std::string SubjectId(int k) const override { return fmt::format("SYN{:04d}", k); }
};

// Work split of the passes: fixed, so the results do not depend on the thread count.
constexpr int kParts = 8;

// A block of X: rows are subjects (row-major, so each subject's columns are read in place).
using Block = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Rows [r0, r1) of X, columns [c0, c0 + w): (r1 - r0) by w.
Status ReadBlock(const ShapeSource& s, int r0, int r1, int64_t c0, int64_t w, Block* out, int threads) {
  out->resize(r1 - r0, w);
  std::vector<Status> st(r1 - r0);
  ParallelFor(
      r1 - r0, [&](int k) { st[k] = s.Read(r0 + k, c0, w, out->row(k).data()); }, threads);
  for (int k = 0; k < r1 - r0; ++k) {
    if (!st[k].ok()) return st[k].error().WithContext(s.SubjectId(r0 + k));
  }
  return OkStatus();
}

// G rows [r0, N) against all columns 0..N-1 (the lower block for an update, everything for a build).
// The chunks of X read by the Gram pass, kept for the core pass when they fit (ModelOptions::cache_bytes).
using ChunkCache = std::vector<Block>;

Status GramPass(const ShapeSource& s, int r0, const ModelOptions& o, const ModelProgress& progress, Eigen::MatrixXd* G,
                ChunkCache* cache) {
  const int N = s.subjects();
  const int64_t M = s.row_length();
  const bool keep = static_cast<double>(N) * static_cast<double>(M) * 8.0 <= static_cast<double>(o.cache_bytes);
  Block Xc;
  for (int64_t c0 = 0; c0 < M; c0 += o.chunk) {
    const int64_t w = std::min<int64_t>(o.chunk, M - c0);
    FR_RETURN_IF_ERROR(ReadBlock(s, 0, N, c0, w, &Xc, o.threads));
    // G's lower triangle (or its new rows) in kParts row blocks of about equal work, in parallel; the
    // blocks do not depend on the thread count, so neither does G.
    std::vector<int> b(kParts + 1);
    for (int t = 0; t <= kParts; ++t) {
      b[t] = r0 == 0 ? static_cast<int>(std::lround(N * std::sqrt(static_cast<double>(t) / kParts)))
                     : r0 + static_cast<int>((static_cast<int64_t>(N - r0) * t) / kParts);
    }
    ParallelFor(
        kParts,
        [&](int t) {
          const int rows = b[t + 1] - b[t];
          if (rows <= 0) return;
          const int cols = r0 == 0 ? b[t + 1] : N;
          G->block(b[t], 0, rows, cols).noalias() += Xc.middleRows(b[t], rows) * Xc.topRows(cols).transpose();
        },
        o.threads);
    if (keep) cache->push_back(Xc);
    if (progress) progress("gram", c0 + w, M);
  }
  if (r0 == 0) {
    *G = G->triangularView<Eigen::Lower>();
    G->triangularView<Eigen::StrictlyUpper>() = G->transpose();
  } else {
    G->topRightCorner(r0, N - r0) = G->bottomLeftCorner(N - r0, r0).transpose();
  }
  return OkStatus();
}

Result<BilinearModel> Finish(const ShapeSource& s, Eigen::MatrixXd G, const ModelOptions& o,
                             const ModelProgress& progress, ChunkCache* cache) {
  const int N = s.subjects();
  const int64_t M = s.row_length();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(G);
  if (es.info() != Eigen::Success) return MakeError(ErrorCode::kInternal, "model: eigen-decomposition failed");
  const int K = std::min(o.identity_rank, N);
  BilinearModel m;
  m.vertices = static_cast<int>(M / (3 * kModelExpressions));
  for (int n = 0; n < N; ++n) m.subjects.push_back(s.SubjectId(n));
  m.gram = std::move(G);
  m.eigenvalues = es.eigenvalues().reverse();
  m.identity.resize(N, K);
  for (int k = 0; k < K; ++k) {
    Eigen::VectorXd u = es.eigenvectors().col(N - 1 - k);
    Eigen::Index big;
    u.cwiseAbs().maxCoeff(&big);
    if (u[big] < 0) u = -u;
    m.identity.col(k) = u;
  }
  m.id_mean = m.identity.colwise().mean().transpose();
  m.id_var = (m.identity.rowwise() - m.id_mean.transpose()).colwise().squaredNorm().transpose() / std::max(1, N);
  m.core.resize(M, K);
  Block Xc;
  size_t chunk_index = 0;
  for (int64_t c0 = 0; c0 < M; c0 += o.chunk, ++chunk_index) {
    const int64_t w = std::min<int64_t>(o.chunk, M - c0);
    if (chunk_index < cache->size()) {
      Xc = std::move((*cache)[chunk_index]);
    } else if (Status st = ReadBlock(s, 0, N, c0, w, &Xc, o.threads); !st.ok()) {
      return st.error();
    }
    ParallelFor(
        kParts,
        [&](int t) {
          const int64_t a = w * t / kParts, len = w * (t + 1) / kParts - a;
          if (len > 0) m.core.middleRows(c0 + a, len) = (Xc.middleCols(a, len).transpose() * m.identity).cast<float>();
        },
        o.threads);
    if (progress) progress("core", c0 + w, M);
  }
  FR_ASSIGN_OR_RETURN(m.colour, BuildColourModel(s, o.colour_rank));
  return m;
}

Status CheckSource(const ShapeSource& s) {
  if (s.subjects() < 1) return MakeError(ErrorCode::kInvalidArgument, "model: no subjects");
  if (s.row_length() <= 0 || s.row_length() % (3 * kModelExpressions) != 0) {
    return MakeError(ErrorCode::kInvalidArgument, "model: rows are not 52 shapes of 3V coordinates");
  }
  return OkStatus();
}

}  // namespace

Result<std::unique_ptr<ShapeSource>> RigFileSource(const std::vector<std::filesystem::path>& rigs) {
  auto src = std::make_unique<RigFiles>();
  for (const auto& p : rigs) {
    FR_ASSIGN_OR_RETURN(auto r, ArrayFileReader::Open(p));
    if (r.meta().value("format", "") != "facerig-rig") {
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not a rig file (from `recon rig`)", p.string()));
    }
    FR_ASSIGN_OR_RETURN(auto shape, r.Shape(kRigShapesArray));
    if (shape.size() != 3 || shape[0] != kRigShapes || shape[2] != 3) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: shapes are not 52 by V by 3", p.string()));
    }
    const int64_t m = kRigShapes * shape[1] * 3;
    if (src->m != 0 && m != src->m) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("{}: {} vertices, the other rigs {} (mismatched topology)", p.string(), shape[1],
                                   src->m / (3 * kRigShapes)));
    }
    src->m = m;
    src->ids.push_back(r.meta().value("subject", p.stem().string()));
    src->readers.push_back(std::move(r));
  }
  return std::unique_ptr<ShapeSource>(std::move(src));
}

std::unique_ptr<ShapeSource> MatrixSource(Eigen::MatrixXd X, std::vector<std::string> ids) {
  auto s = std::make_unique<Matrix>();
  s->X = std::move(X);
  s->ids = std::move(ids);
  return s;
}

std::unique_ptr<ShapeSource> FunctionSource(int subjects, int64_t row_length,
                                            std::function<void(int, int64_t, int64_t, double*)> row) {
  auto s = std::make_unique<Function>();
  s->n = subjects;
  s->m = row_length;
  s->fn = std::move(row);
  return s;
}

Result<BilinearModel> BuildModel(const ShapeSource& s, const ModelOptions& o, const ModelProgress& progress) {
  FR_RETURN_IF_ERROR(o.Check());
  FR_RETURN_IF_ERROR(CheckSource(s));
  for (int n = 0; n < s.subjects(); ++n) {
    for (int k = 0; k < n; ++k) {
      if (s.SubjectId(k) == s.SubjectId(n)) {
        return MakeError(ErrorCode::kAlreadyExists, fmt::format("model: subject {} given twice", s.SubjectId(n)));
      }
    }
  }
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(s.subjects(), s.subjects());
  ChunkCache cache;
  FR_RETURN_IF_ERROR(GramPass(s, 0, o, progress, &G, &cache));
  return Finish(s, std::move(G), o, progress, &cache);
}

Result<BilinearModel> UpdateModel(const BilinearModel& model, const ShapeSource& s, const ModelOptions& o,
                                  const ModelProgress& progress) {
  FR_RETURN_IF_ERROR(o.Check());
  FR_RETURN_IF_ERROR(CheckSource(s));
  const int n0 = static_cast<int>(model.subjects.size());
  if (s.row_length() != model.row_length()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("model update: rigs of {} vertices, the model {} (mismatched topology)",
                                 s.row_length() / (3 * kModelExpressions), model.vertices));
  }
  if (s.subjects() <= n0) return MakeError(ErrorCode::kInvalidArgument, "model update: no new subject");
  for (int n = 0; n < n0; ++n) {
    if (s.SubjectId(n) != model.subjects[n]) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("model update: subject {} is {}, the model has {} there", n, s.SubjectId(n), model.subjects[n]));
    }
  }
  for (int n = n0; n < s.subjects(); ++n) {
    for (int k = 0; k < n; ++k) {
      if (s.SubjectId(k) == s.SubjectId(n)) {
        return MakeError(ErrorCode::kAlreadyExists,
                         fmt::format("model update: subject {} is in the model already (use `recon model rebuild` to "
                                     "replace its rig)",
                                     s.SubjectId(n)));
      }
    }
  }
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(s.subjects(), s.subjects());
  G.topLeftCorner(n0, n0) = model.gram;
  ChunkCache cache;
  FR_RETURN_IF_ERROR(GramPass(s, n0, o, progress, &G, &cache));
  return Finish(s, std::move(G), o, progress, &cache);
}

Eigen::MatrixXd BilinearModel::Shape(const Eigen::VectorXd& w, int e) const {
  const int64_t n3 = 3 * static_cast<int64_t>(vertices);
  Eigen::VectorXd x = core.middleRows(e * n3, n3).cast<double>() * w;
  return Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(x.data(), vertices, 3);
}

Eigen::MatrixXd BilinearModel::Evaluate(const Eigen::VectorXd& w, const Eigen::VectorXd& x) const {
  Eigen::MatrixXd B0 = Shape(w, 0), V = x.size() > 0 ? Eigen::MatrixXd(x[0] * B0) : B0;
  for (int e = 1; e < std::min<int>(kModelExpressions, static_cast<int>(x.size())); ++e) {
    if (x[e] != 0) V += x[e] * (Shape(w, e) - B0);
  }
  return V;
}

double BilinearModel::Explained() const {
  const double total = eigenvalues.sum();
  return total > 0 ? eigenvalues.head(rank()).sum() / total : 0;
}

Result<double> ReconstructionRmsMm(const BilinearModel& m, const ShapeSource& s, int n) {
  const int64_t M = s.row_length();
  if (M != m.row_length()) return MakeError(ErrorCode::kInvalidArgument, "model: source of another topology");
  Eigen::VectorXd row(M);
  FR_RETURN_IF_ERROR(s.Read(n, 0, M, row.data()));
  // Identity weights by projection onto the core's columns: u = argmin |C u - x| (C has orthogonal
  // columns, C^T C = diag(lambda_K), when x is one of the model's subjects).
  Eigen::MatrixXd C = m.core.cast<double>();
  Eigen::VectorXd u = (C.transpose() * C).ldlt().solve(C.transpose() * row);
  return std::sqrt((C * u - row).squaredNorm() / (static_cast<double>(M) / 3));
}

Status WriteModelFile(const std::filesystem::path& path, const BilinearModel& m) {
  ArrayFileContents c;
  NdArray core = ToArrayF(m.core);
  core.shape = {kModelExpressions, 3 * static_cast<int64_t>(m.vertices), m.rank()};
  c.arrays["core"] = std::move(core);
  c.arrays["gram"] = ToArray(m.gram);
  c.arrays["eigenvalues"] = ToArray(Eigen::MatrixXd(m.eigenvalues));
  c.arrays["identity"] = ToArray(m.identity);
  c.arrays["id_mean"] = ToArray(Eigen::MatrixXd(m.id_mean));
  c.arrays["id_var"] = ToArray(Eigen::MatrixXd(m.id_var));
  const ColourModel& cm = m.colour;
  if (!cm.empty()) {
    c.arrays["colour_mean"] = ToArray(Eigen::MatrixXd(cm.mean));
    Eigen::MatrixXi subjects(static_cast<Eigen::Index>(cm.subjects.size()), 1);
    for (size_t j = 0; j < cm.subjects.size(); ++j) subjects(static_cast<Eigen::Index>(j), 0) = cm.subjects[j];
    c.arrays["colour_subjects"] = ToArrayI(subjects);
    if (cm.rank() > 0) {
      c.arrays["colour_basis"] = ToArrayF(cm.basis);
      c.arrays["colour_sd"] = ToArray(Eigen::MatrixXd(cm.sd));
      c.arrays["colour_weights"] = ToArray(cm.weights);
    }
  }
  std::vector<std::string> names;
  for (const auto& d : RigShapes()) names.push_back(d.name);
  c.meta = {{"format", "facerig-bilinear"},
            {"version", 1},
            {"subjects", m.subjects},
            {"vertices", m.vertices},
            {"identity_rank", m.rank()},
            {"colour_subjects", cm.subjects.size()},
            {"colour_rank", cm.rank()},
            {"colour_vertices_unseen", cm.vertices_unseen},
            {"colour", "per-vertex skin colour, 0-255 sRGB, RGB order: mean + basis w (unit-variance w)"},
            {"expressions", names},
            {"units", "mm"},
            {"modes", "core [expression e, coordinate 3v + c, identity k]; T = C x3 U_K"},
            {"explained", m.Explained()}};
  return WriteArrayFile(path, c);
}

Result<BilinearModel> ReadModelFile(const std::filesystem::path& path) {
  FR_ASSIGN_OR_RETURN(auto c, ReadArrayFile(path));
  if (c.meta.value("format", "") != "facerig-bilinear") {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not a bilinear model file", path.string()));
  }
  BilinearModel m;
  try {
    m.subjects = c.meta.at("subjects").get<std::vector<std::string>>();
    m.vertices = c.meta.at("vertices").get<int>();
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: bad model metadata: {}", path.string(), e.what()));
  }
  auto get = [&](const char* name, Eigen::MatrixXd* out) -> Status {
    auto a = c.Get(name);
    if (!a.ok()) return a.error().WithContext(path.string());
    NdArray flat = **a;
    if (std::string(name) == "core" && flat.shape.size() == 3)
      flat.shape = {flat.shape[0] * flat.shape[1], flat.shape[2]};
    auto mat = ToMatrixD(flat);
    if (!mat.ok()) return mat.error().WithContext(path.string());
    *out = std::move(*mat);
    return OkStatus();
  };
  Eigen::MatrixXd core, ev, mean, var;
  for (auto [name, out] :
       {std::pair{"core", &core}, std::pair{"gram", &m.gram}, std::pair{"eigenvalues", &ev},
        std::pair{"identity", &m.identity}, std::pair{"id_mean", &mean}, std::pair{"id_var", &var}}) {
    FR_RETURN_IF_ERROR(get(name, out));
  }
  const int N = static_cast<int>(m.subjects.size());
  if (m.gram.rows() != N || m.identity.rows() != N || core.rows() != m.row_length() ||
      core.cols() != m.identity.cols()) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: arrays of inconsistent sizes", path.string()));
  }
  m.core = core.cast<float>();
  m.eigenvalues = ev.col(0);
  m.id_mean = mean.col(0);
  m.id_var = var.col(0);
  if (c.arrays.count("colour_mean")) {
    ColourModel& cm = m.colour;
    Eigen::MatrixXd cmean;
    FR_RETURN_IF_ERROR(get("colour_mean", &cmean));
    auto subj = c.Get("colour_subjects");
    if (!subj.ok()) return subj.error().WithContext(path.string());
    auto si = ToMatrixI(**subj);
    if (!si.ok()) return si.error().WithContext(path.string());
    cm.mean = cmean.col(0);
    cm.subjects.assign(si->data(), si->data() + si->size());
    cm.vertices_unseen = c.meta.value("colour_vertices_unseen", 0);
    const Eigen::Index nc = static_cast<Eigen::Index>(cm.subjects.size());
    if (c.arrays.count("colour_basis")) {
      Eigen::MatrixXd basis, sd;
      FR_RETURN_IF_ERROR(get("colour_basis", &basis));
      FR_RETURN_IF_ERROR(get("colour_sd", &sd));
      FR_RETURN_IF_ERROR(get("colour_weights", &cm.weights));
      cm.basis = basis.cast<float>();
      cm.sd = sd.col(0);
    } else {
      cm.basis.resize(cm.mean.size(), 0);
      cm.weights.resize(nc, 0);
    }
    bool ok = cm.mean.size() == 3 * static_cast<Eigen::Index>(m.vertices) && cm.basis.rows() == cm.mean.size() &&
              cm.sd.size() == cm.basis.cols() && cm.weights.rows() == nc && cm.weights.cols() == cm.basis.cols();
    for (int j : cm.subjects) ok = ok && j >= 0 && j < N;
    if (!ok)
      return MakeError(ErrorCode::kCorrupt, fmt::format("{}: colour arrays of inconsistent sizes", path.string()));
  }
  return m;
}

}  // namespace facerig::recon
