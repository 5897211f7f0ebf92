#include "recon/template/template.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "common/base/log.h"
#include "common/base/parallel.h"

namespace facerig::recon {

Status TemplateOptions::Check() const {
  if (identities < 0 || identities > 100) {
    return MakeError(ErrorCode::kInvalidArgument, "template: identities must be in 0..100");
  }
  if (!ict_dir.empty() && !std::filesystem::is_directory(ict_dir)) {
    return MakeError(ErrorCode::kNotFound, fmt::format("template: ICT FaceKit folder {} does not exist", ict_dir.string()));
  }
  return OkStatus();
}

Result<Template> LoadTemplate(const TemplateOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  IctLoadOptions lo;
  lo.identities = o.identities;
  lo.expressions = o.expressions;
  auto model = LoadIctModel(o.ict_dir.empty() ? DefaultIctDir() : o.ict_dir, lo);
  if (!model.ok()) return model.error().WithContext("template");
  auto m = std::make_shared<IctModel>(std::move(*model));
  const int n = IctRegions::kSkinEnd + 1;
  Template t;
  t.model = m;
  t.mesh.V = m->neutral.topRows(n) * kMmPerCm;
  std::vector<int> tris = m->TrianglesInRange(0, IctRegions::kSkinEnd);
  t.mesh.F.resize(tris.size(), 3);
  t.mesh.FUV.resize(tris.size(), 3);
  for (size_t i = 0; i < tris.size(); ++i) {
    t.mesh.F.row(i) = m->triangles.row(tris[i]);
    t.mesh.FUV.row(i) = m->triangle_uvs.row(tris[i]);
  }
  t.mesh.UV = m->uvs;
  t.landmarks = m->landmarks;
  for (int v : t.landmarks) {
    if (v < 0 || v >= n) return MakeError(ErrorCode::kCorrupt, fmt::format("template: landmark vertex {} is not on the skin", v));
  }
  t.region.resize(n);
  for (int v = 0; v < n; ++v) {
    t.region[v] = v <= 6705 ? Region::kNarrowFace : v <= IctRegions::kFaceEnd ? Region::kFace : Region::kHeadNeck;
  }
  FR_RETURN_IF_ERROR(CheckMesh(t.mesh, "template"));
  // Distance of each head/neck vertex to the face region (brute force over the face's vertices, once).
  for (int v = 0; v < n; ++v) {
    if (t.InFace(v)) t.face_vertices.push_back(v);
  }
  const std::vector<int>& face = t.face_vertices;
  t.face_distance_mm.assign(n, 0.0);
  ParallelFor(n, [&](int i) {
    if (t.InFace(i)) return;
    double best = std::numeric_limits<double>::infinity();
    for (int j : face) best = std::min(best, (t.mesh.V.row(i) - t.mesh.V.row(j)).squaredNorm());
    t.face_distance_mm[i] = std::sqrt(best);
  });
  Logger("recon.template")
      ->info("{} vertices, {} triangles, {} UVs from {}", n, t.mesh.F.rows(), t.mesh.UV.rows(),
             (o.ict_dir.empty() ? DefaultIctDir() : o.ict_dir).string());
  return t;
}

Result<Eigen::MatrixXd> Template::Posed(const std::map<std::string, double>& weights) const {
  Eigen::MatrixXd X = mesh.V;
  const int n = num_vertices();
  for (const auto& [name, w] : weights) {
    auto it = model->expression.find(name);
    if (it == model->expression.end()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("template: no blendshape named '{}' (was it loaded with expressions?)", name));
    }
    X += (w * kMmPerCm) * it->second.topRows(n).cast<double>();
  }
  return X;
}

Eigen::MatrixXd Template::IdentityMode(int k) const {
  return model->identity[k].topRows(num_vertices()).cast<double>() * kMmPerCm;
}

Eigen::MatrixXd Template::LandmarkPositions(const Eigen::MatrixXd& V) const {
  Eigen::MatrixXd L(landmarks.size(), 3);
  for (size_t i = 0; i < landmarks.size(); ++i) L.row(i) = V.row(landmarks[i]);
  return L;
}

}  // namespace facerig::recon
