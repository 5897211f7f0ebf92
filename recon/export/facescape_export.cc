#include "recon/export/facescape_export.h"

#include <fmt/format.h>

#include <algorithm>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "common/protocol/expression_protocol.h"
#include "recon/export/npz.h"
#include "recon/mesh/mesh.h"
#include "recon/rig/blendshapes.h"

namespace facerig::recon {
namespace fs = std::filesystem;

Status NpzExportOptions::Check() const {
  if (uv_mask_size < 16 || uv_mask_size > 8192) {
    return MakeError(ErrorCode::kInvalidArgument, "export: uv mask size must be in [16, 8192]");
  }
  return OkStatus();
}

namespace {
std::vector<int32_t> Flat(const Eigen::MatrixXi& M, int add) {
  std::vector<int32_t> v;
  v.reserve(static_cast<size_t>(M.size()));
  for (Eigen::Index r = 0; r < M.rows(); ++r) {
    for (Eigen::Index c = 0; c < M.cols(); ++c) v.push_back(M(r, c) + add);
  }
  return v;
}

// Each vertex's mirror image under x -> -x: the nearest vertex to (-x, y, z), by a uniform grid.
std::vector<int32_t> Symmetry(const Eigen::MatrixXd& V) {
  const int n = static_cast<int>(V.rows());
  const double cell = 4.0;  // mm
  std::unordered_multimap<int64_t, int> grid;
  auto key = [&](double x, double y, double z) {
    auto q = [&](double a) { return static_cast<int64_t>(std::floor(a / cell)) & 0x1FFFFF; };
    return (q(x) << 42) | (q(y) << 21) | q(z);
  };
  for (int v = 0; v < n; ++v) grid.emplace(key(V(v, 0), V(v, 1), V(v, 2)), v);
  std::vector<int32_t> sym(n);
  for (int v = 0; v < n; ++v) {
    const Eigen::RowVector3d p(-V(v, 0), V(v, 1), V(v, 2));
    int best = -1;
    double bd = 1e300;
    for (int r = 1; best < 0 && r < 64; r *= 2) {
      for (int dx = -r; dx <= r; ++dx)
        for (int dy = -r; dy <= r; ++dy)
          for (int dz = -r; dz <= r; ++dz) {
            auto range = grid.equal_range(key(p.x() + dx * cell, p.y() + dy * cell, p.z() + dz * cell));
            for (auto it = range.first; it != range.second; ++it) {
              const double d = (V.row(it->second) - p).squaredNorm();
              if (d < bd) bd = d, best = it->second;
            }
          }
    }
    sym[v] = best < 0 ? v : best;
  }
  return sym;
}
}  // namespace

Status ExportBilinearNpz(const BilinearModel& m, const Template& t, const std::vector<SubjectRecord>& records,
                         const fs::path& npz, const NpzExportOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  if (m.vertices != t.num_vertices()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("export: the model has {} vertices, the template {} (another topology)", m.vertices,
                                 t.num_vertices()));
  }
  if (!t.mesh.has_uv()) return MakeError(ErrorCode::kFailedPrecondition, "export: the template has no UVs");
  const int V = m.vertices, K = m.rank(), E = kModelExpressions;
  const int64_t n3 = 3 * static_cast<int64_t>(V);
  NpzWriter w;
  {  // core [3V, 52, K] from ours [52 * 3V, K]
    std::vector<float> core(static_cast<size_t>(n3) * E * K);
    for (int64_t i = 0; i < n3; ++i) {
      for (int e = 0; e < E; ++e) {
        for (int k = 0; k < K; ++k) core[(static_cast<size_t>(i) * E + e) * K + k] = m.core(e * n3 + i, k);
      }
    }
    w.AddF32("shape_bm_core", {n3, E, K}, core);
  }
  {  // colour: ours is RGB per vertex; the loader reads BGR (its gen_face_color swaps to RGB)
    const ColourModel& cm = m.colour;
    const int Kc = cm.rank();
    auto bgr = [](int64_t i) { return i - i % 3 + (2 - i % 3); };  // element of the other order
    std::vector<float> mean(static_cast<size_t>(n3), 128.0f), core(static_cast<size_t>(n3) * Kc);
    if (!cm.empty()) {
      for (int64_t i = 0; i < n3; ++i) {
        mean[static_cast<size_t>(bgr(i))] = static_cast<float>(cm.mean[i]);
        for (int k = 0; k < Kc; ++k) core[static_cast<size_t>(bgr(i)) * Kc + k] = cm.basis(i, k);
      }
      std::vector<double> cw;
      for (Eigen::Index j = 0; j < cm.weights.rows(); ++j)
        for (int k = 0; k < Kc; ++k) cw.push_back(cm.weights(j, k));
      w.AddF64("color_weights", {cm.weights.rows(), Kc}, cw);
      w.AddI32("color_subjects", {static_cast<int64_t>(cm.subjects.size())},
               std::vector<int32_t>(cm.subjects.begin(), cm.subjects.end()));
    }
    w.AddF32("color_bm_core", {n3, Kc}, core);
    w.AddF32("color_bm_mean", {n3}, mean);
  }
  const Eigen::MatrixXi& F = t.mesh.F;
  const Eigen::MatrixXi& FUV = t.mesh.FUV;
  w.AddI32("fv_indices", {F.rows(), 3}, Flat(F, 1));
  w.AddI32("ft_indices", {FUV.rows(), 3}, Flat(FUV, 1));
  std::vector<float> uv;
  for (Eigen::Index r = 0; r < t.mesh.UV.rows(); ++r) {
    uv.push_back(static_cast<float>(t.mesh.UV(r, 0)));
    uv.push_back(static_cast<float>(t.mesh.UV(r, 1)));
  }
  w.AddF32("texcoords", {t.mesh.UV.rows(), 2}, uv);
  // The front: the face region's vertices and the triangles among them.
  std::vector<int32_t> front, local(V, -1), ffv, fft;
  for (int v = 0; v < V; ++v) {
    if (t.InFace(v)) {
      local[v] = static_cast<int32_t>(front.size());
      front.push_back(v);
    }
  }
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    if (local[F(f, 0)] < 0 || local[F(f, 1)] < 0 || local[F(f, 2)] < 0) continue;
    for (int c = 0; c < 3; ++c) {
      ffv.push_back(local[F(f, c)] + 1);
      fft.push_back(FUV(f, c) + 1);
    }
  }
  const int64_t nff = static_cast<int64_t>(ffv.size() / 3);
  w.AddI32("v_indices_front", {static_cast<int64_t>(front.size())}, front);
  w.AddI32("vc_dict_front", {static_cast<int64_t>(front.size())}, front);
  w.AddI32("fv_indices_front", {nff, 3}, ffv);
  w.AddI32("ft_indices_front", {nff, 3}, fft);
  w.AddI32("vert_num", {}, {V});
  w.AddI32("face_num", {}, {static_cast<int32_t>(F.rows())});
  w.AddI32("frontal_vert_num", {}, {static_cast<int32_t>(front.size())});
  w.AddI32("frontal_face_num", {}, {static_cast<int32_t>(nff)});
  {  // UV mask of the front's triangles (v up, as texture space: row 0 is v = 1)
    const int S = o.uv_mask_size;
    cv::Mat mask(S, S, CV_8UC1, cv::Scalar(0));
    for (Eigen::Index f = 0; f < F.rows(); ++f) {
      if (local[F(f, 0)] < 0 || local[F(f, 1)] < 0 || local[F(f, 2)] < 0) continue;
      cv::Point p[3];
      for (int c = 0; c < 3; ++c) {
        const double u = t.mesh.UV(FUV(f, c), 0), v = t.mesh.UV(FUV(f, c), 1);
        p[c] = cv::Point(static_cast<int>(std::lround(u * (S - 1))), static_cast<int>(std::lround((1 - v) * (S - 1))));
      }
      cv::fillConvexPoly(mask, p, 3, cv::Scalar(255));
    }
    std::vector<uint8_t> mv(mask.datastart, mask.dataend);
    w.AddU8("facial_mask", {S, S}, mv);
  }
  w.AddI32("sym_dict", {V}, Symmetry(t.mesh.V));
  w.AddI32("lm_list_v16", {static_cast<int64_t>(t.landmarks.size())},
           std::vector<int32_t>(t.landmarks.begin(), t.landmarks.end()));
  std::vector<int32_t> ident(V);
  for (int v = 0; v < V; ++v) ident[v] = v;
  w.AddI32("vert_10to16_dict", {V}, ident);
  w.AddI32("vert_16to10_dict", {V}, ident);
  std::vector<float> mean(K), var(K);
  for (int k = 0; k < K; ++k) mean[k] = static_cast<float>(m.id_mean[k]), var[k] = static_cast<float>(m.id_var[k]);
  w.AddF32("id_mean", {K}, mean);
  w.AddF32("id_var", {K}, var);
  std::vector<double> idw;
  for (Eigen::Index n = 0; n < m.identity.rows(); ++n) {
    for (int k = 0; k < K; ++k) idw.push_back(m.identity(n, k));
  }
  w.AddF64("id_weights", {m.identity.rows(), K}, idw);
  std::string names;
  for (const auto& d : RigShapes()) names += (names.empty() ? "" : "\n") + d.name;
  w.AddU8("exp_names", {static_cast<int64_t>(names.size())}, std::vector<uint8_t>(names.begin(), names.end()));
  w.AddI32("model_version", {}, {o.model_version});
  FR_RETURN_IF_ERROR(w.Write(npz));
  // The info list.
  nlohmann::json info = nlohmann::json::array();
  for (size_t n = 0; n < m.subjects.size(); ++n) {
    nlohmann::json row{{"index", n + 1}, {"subject", m.subjects[n]}, {"valid", true}};
    if (o.with_personal) {
      auto it =
          std::find_if(records.begin(), records.end(), [&](const SubjectRecord& r) { return r.code == m.subjects[n]; });
      if (it != records.end()) {
        row["gender"] = it->gender;
        row["age"] = it->age ? nlohmann::json(*it->age) : nlohmann::json();
      }
    }
    info.push_back(row);
  }
  nlohmann::json j{{"model_version", o.model_version},
                   {"identities", info},
                   {"personal_fields", o.with_personal},
                   {"npz", npz.filename().string()}};
  return AtomicWriteFile(npz.parent_path() / (npz.stem().string() + "_info.json"), j.dump(1));
}

Result<int> ExportTuLayout(const fs::path& session_out, int index, const fs::path& out) {
  const auto& protocol = FaceScapeProtocol();
  int done = 0;
  for (size_t k = 0; k < protocol.size(); ++k) {
    const std::string& exp = protocol[k];
    const fs::path src = session_out / exp;
    if (!fs::exists(src / "tu.obj")) continue;
    const std::string stem = fmt::format("{}_{}", k + 1, exp);
    const fs::path reg = out / std::to_string(index) / "models_reg";
    FR_ASSIGN_OR_RETURN(auto obj, ReadFile(src / "tu.obj"));
    const bool textured = fs::exists(src / "texture.png");
    std::string head = textured ? fmt::format("mtllib ./{}.mtl\nusemtl material_0\n", stem) : std::string();
    FR_RETURN_IF_ERROR(AtomicWriteFile(reg / (stem + ".obj"), head + obj));
    if (textured) {
      FR_ASSIGN_OR_RETURN(auto tex, ReadFile(src / "texture.png"));
      FR_RETURN_IF_ERROR(AtomicWriteFile(reg / (stem + ".png"), tex));
      const std::string mtl = fmt::format(
          "newmtl material_0\nKa 0.200000 0.200000 0.200000\nKd 0.800000 0.800000 0.800000\nKs 0.000000 0.000000 "
          "0.000000\nillum 1\nmap_Kd {}.png\n",
          stem);
      FR_RETURN_IF_ERROR(AtomicWriteFile(reg / (stem + ".mtl"), mtl));
    }
    if (fs::exists(src / "dpmap.png")) {
      FR_ASSIGN_OR_RETURN(auto dp, ReadFile(src / "dpmap.png"));
      if (Status s = AtomicWriteFile(out / std::to_string(index) / "dpmap" / (stem + ".png"), dp); !s.ok())
        return s.error();
    }
    ++done;
  }
  if (done == 0) {
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("export: {} holds no <expression>/tu.obj", session_out.string()));
  }
  return done;
}

Result<int> ExportMultiView(const std::vector<MultiViewTake>& takes, int index, const fs::path& out) {
  const auto& protocol = FaceScapeProtocol();
  int written = 0;
  for (const MultiViewTake& t : takes) {
    auto it = std::find(protocol.begin(), protocol.end(), t.expression);
    if (it == protocol.end()) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("export: '{}' is not a protocol expression", t.expression));
    }
    const fs::path dir = out / std::to_string(index) / fmt::format("{}_{}", (it - protocol.begin()) + 1, t.expression);
    auto cams = ReadParamsJson(t.params);
    if (!cams.ok()) return cams.error().WithContext("export: " + t.expression);
    std::map<std::string, int> by_serial;
    for (size_t c = 0; c < cams->size(); ++c) by_serial[(*cams)[c].serial] = static_cast<int>(c);
    std::vector<char> have(cams->size(), 0);
    for (const auto& [serial, photo] : t.photos) {
      auto c = by_serial.find(serial);
      if (c == by_serial.end()) {
        return MakeError(ErrorCode::kNotFound, fmt::format("export: {}: body {} is not a camera of {}", photo.string(),
                                                           serial, t.params.string()));
      }
      auto bytes = ReadFile(photo);
      if (!bytes.ok()) return bytes.error().WithContext("export");
      FR_RETURN_IF_ERROR(AtomicWriteFile(dir / fmt::format("{}.jpg", (*cams)[c->second].index), *bytes));
      have[c->second] = 1;
      ++written;
    }
    // The session's cameras, _valid only where a photo is here.
    FR_ASSIGN_OR_RETURN(auto text, ReadFile(t.params));
    nlohmann::json pj = nlohmann::json::parse(text, nullptr, false);
    if (!pj.is_object()) return MakeError(ErrorCode::kInvalidArgument, "export: " + t.params.string() + " is not JSON");
    for (size_t c = 0; c < cams->size(); ++c) pj[fmt::format("{}_valid", (*cams)[c].index)] = have[c] != 0;
    FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "params.json", pj.dump(1) + "\n"));
  }
  return written;
}

}  // namespace facerig::recon
