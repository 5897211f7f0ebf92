#include "recon/rig/rig_io.h"

#include <fmt/format.h>

#include "common/fs/array_file.h"

namespace facerig::recon {

Status WriteRigFile(const std::filesystem::path& path, const std::string& subject, const RigResult& rig,
                    const RigOptions& o) {
  const Eigen::Index nv = rig.neutral.rows();
  if (rig.delta.size() != static_cast<size_t>(kRigExpressions)) {
    return MakeError(ErrorCode::kInvalidArgument, "rig file: the rig does not have 51 blendshapes");
  }
  Eigen::MatrixXd shapes(kRigShapes, 3 * nv);  // row e: B_e flattened (3v + c)
  for (int e = 0; e < kRigShapes; ++e) {
    Eigen::MatrixXd B = rig.Shape(e);
    for (Eigen::Index v = 0; v < nv; ++v) shapes.block(e, 3 * v, 1, 3) = B.row(v);
  }
  ArrayFileContents c;
  NdArray s = ToArray(shapes, DType::kF32);
  s.shape = {kRigShapes, nv, 3};
  c.arrays[kRigShapesArray] = std::move(s);
  c.arrays["weights"] = ToArray(rig.weights);
  c.arrays["nominal"] = ToArray(rig.nominal);
  Eigen::MatrixXd residual(static_cast<Eigen::Index>(rig.residual_mm.size()), 1);
  for (size_t j = 0; j < rig.residual_mm.size(); ++j) residual(static_cast<Eigen::Index>(j), 0) = rig.residual_mm[j];
  c.arrays["residual_mm"] = ToArray(residual);
  const bool colour = rig.colour_rgb.rows() > 0;
  if (colour) {
    if (rig.colour_rgb.rows() != nv || rig.colour_rgb.cols() != 3 ||
        rig.colour_valid.size() != static_cast<size_t>(nv)) {
      return MakeError(ErrorCode::kInvalidArgument, "rig file: the colours are not one RGB per vertex");
    }
    c.arrays[kRigColourArray] = ToArrayF(rig.colour_rgb);
    Eigen::MatrixXi valid(nv, 1);
    for (Eigen::Index v = 0; v < nv; ++v) valid(v, 0) = rig.colour_valid[static_cast<size_t>(v)];
    c.arrays[kRigColourValidArray] = ToArrayI(valid);
  }
  std::vector<std::string> names;
  for (const auto& d : RigShapes()) names.push_back(d.name);
  c.meta = {{"format", "facerig-rig"},
            {"version", 1},
            {"subject", subject},
            {"expressions", rig.expressions},
            {"shape_names", names},
            {"vertices", nv},
            {"units", "mm"},
            {"colour", colour ? "neutral texture per vertex, 0-255 sRGB, RGB" : "none"},
            {"seconds", rig.seconds},
            {"options",
             {{"iterations", o.iterations},
              {"beta", o.beta},
              {"gamma_mm2", o.gamma_mm2},
              {"schedule", o.schedule},
              {"beta_floor", o.beta_floor},
              {"kappa", o.kappa},
              {"m_ref", o.m_ref},
              {"stable_max_mm", o.stable_max_mm},
              {"prior", RigPriorName(o.prior)}}},
            {"prior_used", RigPriorName(rig.prior)}};
  return WriteArrayFile(path, c);
}

Result<std::pair<Eigen::MatrixXf, std::vector<int32_t>>> ReadRigColours(const ArrayFileContents& c, int vertices) {
  auto rgb = c.Get(kRigColourArray);
  auto valid = c.Get(kRigColourValidArray);
  if (!rgb.ok() || !valid.ok()) return MakeError(ErrorCode::kCorrupt, "rig file: colour arrays incomplete");
  if ((*rgb)->shape != std::vector<int64_t>{vertices, 3} || (*valid)->shape != std::vector<int64_t>{vertices, 1}) {
    return MakeError(ErrorCode::kCorrupt, "rig file: colour arrays are not V by 3 and V by 1");
  }
  FR_ASSIGN_OR_RETURN(auto m, ToMatrixD(**rgb));
  FR_ASSIGN_OR_RETURN(auto vi, ToMatrixI(**valid));
  std::vector<int32_t> flags(vi.data(), vi.data() + vi.size());
  return std::pair{Eigen::MatrixXf(m.cast<float>()), std::move(flags)};
}

Result<RigFileInfo> ReadRigFile(const std::filesystem::path& path, RigResult* rig) {
  FR_ASSIGN_OR_RETURN(auto c, ReadArrayFile(path));
  if (c.meta.value("format", "") != "facerig-rig") {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: not a rig file (from `recon rig`)", path.string()));
  }
  RigFileInfo info;
  try {
    info.subject = c.meta.at("subject").get<std::string>();
    info.vertices = c.meta.at("vertices").get<int>();
    info.expressions = c.meta.at("expressions").get<std::vector<std::string>>();
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: bad rig metadata: {}", path.string(), e.what()));
  }
  if (!rig) return info;
  auto s = c.Get(kRigShapesArray);
  if (!s.ok()) return s.error().WithContext(path.string());
  if ((*s)->shape != std::vector<int64_t>{kRigShapes, info.vertices, 3}) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: shapes array is not 52 by V by 3", path.string()));
  }
  NdArray flat = **s;
  flat.shape = {kRigShapes, 3 * static_cast<int64_t>(info.vertices)};
  auto M = ToMatrixD(flat);
  if (!M.ok()) return M.error().WithContext(path.string());
  auto shape = [&](int e) {
    Eigen::MatrixXd B(info.vertices, 3);
    for (int v = 0; v < info.vertices; ++v) B.row(v) = M->block(e, 3 * v, 1, 3);
    return B;
  };
  rig->neutral = shape(0);
  rig->delta.clear();
  for (int e = 1; e < kRigShapes; ++e) rig->delta.push_back(shape(e) - rig->neutral);
  rig->expressions = info.expressions;
  for (const char* name : {"weights", "nominal"}) {
    auto a = c.Get(name);
    if (!a.ok()) return a.error().WithContext(path.string());
    auto m = ToMatrixD(**a);
    if (!m.ok()) return m.error().WithContext(path.string());
    (std::string(name) == "weights" ? rig->weights : rig->nominal) = *m;
  }
  if (c.arrays.count(kRigColourArray)) {
    FR_ASSIGN_OR_RETURN(auto colours, ReadRigColours(c, info.vertices));
    rig->colour_rgb = std::move(colours.first);
    rig->colour_valid = std::move(colours.second);
  }
  auto r = c.Get("residual_mm");
  if (r.ok()) {
    auto m = ToMatrixD(**r);
    if (m.ok()) rig->residual_mm.assign(m->data(), m->data() + m->size());
  }
  return info;
}

}  // namespace facerig::recon
