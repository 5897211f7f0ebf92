#include "common/ict/ict_model.h"

#include <fmt/format.h>

#include <charconv>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "common/base/parallel.h"
#include "common/fs/atomic_file.h"

namespace facerig {
namespace fs = std::filesystem;

IctPart PartOfVertex(int v) {
  if (v <= IctRegions::kSkinEnd) return IctPart::kSkin;
  if (v <= IctRegions::kMouthSocketEnd) return IctPart::kMouthSocket;
  if (v <= 14061) return IctPart::kEyeSocket;
  if (v <= 17038) return IctPart::kGumsTongue;
  if (v <= 21450) return IctPart::kTeeth;
  if (v <= IctRegions::kEyeballRightEnd) return IctPart::kEyeball;
  return IctPart::kOther;
}

std::vector<int> IctModel::TrianglesInRange(int first, int last) const {
  std::vector<int> out;
  for (int f = 0; f < triangles.rows(); ++f) {
    bool in = true;
    for (int k = 0; k < 3; ++k) in = in && triangles(f, k) >= first && triangles(f, k) <= last;
    if (in) out.push_back(f);
  }
  return out;
}

Eigen::MatrixXd IctModel::VertexUvs() const {
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(neutral.rows(), 2);
  std::vector<char> seen(neutral.rows(), 0);
  for (int f = 0; f < triangles.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      int v = triangles(f, k);
      if (!seen[v]) {
        seen[v] = 1;
        out.row(v) = uvs.row(triangle_uvs(f, k));
      }
    }
  }
  return out;
}

fs::path DefaultIctDir() {
  if (const char* e = std::getenv("FACERIG_ICT_DIR")) return e;
#ifdef FACERIG_SHARED_DIR_DEFAULT
  return fs::path(FACERIG_SHARED_DIR_DEFAULT) / "ict-facekit";
#else
  return fs::path("../shared/ict-facekit");
#endif
}

namespace {

const char* SkipSpace(const char* p, const char* end) {
  while (p < end && (*p == ' ' || *p == '\t')) ++p;
  return p;
}

bool ParseDouble(const char*& p, const char* end, double* out) {
  p = SkipSpace(p, end);
  auto r = std::from_chars(p, end, *out);
  if (r.ec != std::errc()) return false;
  p = r.ptr;
  return true;
}

struct Obj {
  std::vector<double> v, vt;
  std::vector<std::array<int, 3>> fv, ft;
};

Result<Obj> ParseObj(const fs::path& path, bool faces) {
  FR_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  Obj o;
  const char* p = text.data();
  const char* end = p + text.size();
  int line = 0;
  while (p < end) {
    ++line;
    const char* eol = static_cast<const char*>(memchr(p, '\n', end - p));
    if (!eol) eol = end;
    if (eol - p > 2 && p[0] == 'v' && p[1] == ' ') {
      const char* q = p + 2;
      double x, y, z;
      if (!ParseDouble(q, eol, &x) || !ParseDouble(q, eol, &y) || !ParseDouble(q, eol, &z)) {
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}:{}: bad vertex", path.string(), line));
      }
      o.v.insert(o.v.end(), {x, y, z});
    } else if (faces && eol - p > 3 && p[0] == 'v' && p[1] == 't' && p[2] == ' ') {
      const char* q = p + 3;
      double u, w;
      if (!ParseDouble(q, eol, &u) || !ParseDouble(q, eol, &w)) {
        return MakeError(ErrorCode::kCorrupt, fmt::format("{}:{}: bad texture coordinate", path.string(), line));
      }
      o.vt.insert(o.vt.end(), {u, w});
    } else if (faces && eol - p > 2 && p[0] == 'f' && p[1] == ' ') {
      std::vector<int> vi, ti;
      const char* q = p + 2;
      while (true) {
        q = SkipSpace(q, eol);
        if (q >= eol || *q == '\r') break;
        int a = 0, b = 0;
        auto r = std::from_chars(q, eol, a);
        if (r.ec != std::errc()) return MakeError(ErrorCode::kCorrupt, fmt::format("{}:{}: bad face", path.string(), line));
        q = r.ptr;
        if (q < eol && *q == '/') {
          ++q;
          auto r2 = std::from_chars(q, eol, b);
          if (r2.ec == std::errc()) q = r2.ptr;
          while (q < eol && *q != ' ' && *q != '\t') ++q;  // skip /normal
        }
        vi.push_back(a - 1);
        ti.push_back(b - 1);
      }
      for (size_t k = 1; k + 1 < vi.size(); ++k) {  // fan: quads split along 0-2
        o.fv.push_back({vi[0], vi[k], vi[k + 1]});
        o.ft.push_back({ti[0], ti[k], ti[k + 1]});
      }
    }
    p = eol + 1;
  }
  return o;
}

Result<Eigen::MatrixXf> LoadDelta(const fs::path& path, const Eigen::MatrixXd& neutral) {
  FR_ASSIGN_OR_RETURN(Obj o, ParseObj(path, false));
  if (o.v.size() != static_cast<size_t>(neutral.rows()) * 3) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {} vertices, the neutral has {}", path.string(),
                                                      o.v.size() / 3, neutral.rows()));
  }
  Eigen::MatrixXf d(neutral.rows(), 3);
  for (int i = 0; i < neutral.rows(); ++i) {
    for (int k = 0; k < 3; ++k) d(i, k) = static_cast<float>(o.v[3 * i + k] - neutral(i, k));
  }
  return d;
}

}  // namespace

Result<IctModel> LoadIctModel(const fs::path& dir, const IctLoadOptions& opt) {
  fs::path fx = dir / "FaceXModel";
  if (!fs::exists(fx / "generic_neutral_mesh.obj")) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("no ICT FaceKit at {} (expected FaceXModel/generic_neutral_mesh.obj; set "
                                 "FACERIG_ICT_DIR or -DFACERIG_SHARED_DIR)", dir.string()));
  }
  FR_ASSIGN_OR_RETURN(Obj base, ParseObj(fx / "generic_neutral_mesh.obj", true));
  IctModel m;
  const int nv = static_cast<int>(base.v.size() / 3);
  m.neutral.resize(nv, 3);
  for (int i = 0; i < nv; ++i) m.neutral.row(i) << base.v[3 * i], base.v[3 * i + 1], base.v[3 * i + 2];
  m.uvs.resize(static_cast<int>(base.vt.size() / 2), 2);
  for (int i = 0; i < m.uvs.rows(); ++i) m.uvs.row(i) << base.vt[2 * i], base.vt[2 * i + 1];
  m.triangles.resize(static_cast<int>(base.fv.size()), 3);
  m.triangle_uvs.resize(static_cast<int>(base.fv.size()), 3);
  for (size_t f = 0; f < base.fv.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      m.triangles(f, k) = base.fv[f][k];
      m.triangle_uvs(f, k) = base.ft[f][k];
      if (base.fv[f][k] < 0 || base.fv[f][k] >= nv || base.ft[f][k] < 0 || base.ft[f][k] >= m.uvs.rows()) {
        return MakeError(ErrorCode::kCorrupt, "generic_neutral_mesh.obj: face index out of range");
      }
    }
  }
  FR_ASSIGN_OR_RETURN(std::string idx_text, ReadFile(fx / "vertex_indices.json"));
  auto idx = nlohmann::json::parse(idx_text, nullptr, false);
  if (idx.is_discarded() || !idx.contains("idx_to_landmark_verts") || !idx.contains("expressions")) {
    return MakeError(ErrorCode::kCorrupt, "vertex_indices.json: missing landmarks or expressions");
  }
  m.landmarks = idx["idx_to_landmark_verts"].get<std::vector<int>>();
  m.expression_names = idx["expressions"].get<std::vector<std::string>>();
  if (m.landmarks.size() != 68) return MakeError(ErrorCode::kCorrupt, "vertex_indices.json: expected 68 landmarks");
  // The 100 identity and 53 expression files (about 110 MB of text) are parsed on every core; the
  // first failure in file order is the one reported.
  std::vector<fs::path> files;
  const int identities = std::min(opt.identities, 100);
  for (int i = 0; i < identities; ++i) files.push_back(fx / fmt::format("identity{:03d}.obj", i));
  if (opt.expressions) {
    for (const auto& name : m.expression_names) files.push_back(fx / (name + ".obj"));
  }
  std::vector<Result<Eigen::MatrixXf>> deltas(files.size(), MakeError(ErrorCode::kInternal, "not loaded"));
  ParallelFor(static_cast<int>(files.size()), [&](int k) { deltas[k] = LoadDelta(files[k], m.neutral); });
  for (size_t k = 0; k < files.size(); ++k) {
    if (!deltas[k].ok()) return deltas[k].error();
    if (static_cast<int>(k) < identities) {
      m.identity.push_back(std::move(*deltas[k]));
    } else {
      m.expression[m.expression_names[k - identities]] = std::move(*deltas[k]);
    }
  }
  return m;
}

}  // namespace facerig
