#include "hw_sim/face/skin.h"

#include <algorithm>
#include <cmath>

namespace facerig::sim {

Eigen::Vector3d FaceCentroidMm(const IctModel& m) {
  return m.neutral.topRows(IctRegions::kFaceEnd + 1).colwise().mean().transpose() * kMmPerCm;
}

Eigen::MatrixXd NeutralBaseMm(const IctModel& m, const Subject& s) { return BaseMeshMm(m, s, nullptr); }

namespace {
// The skin of a performance over a rest frame made once by the caller.
Skin BuildSkinAt(const IctModel& m, const RestFrame& rest, const Subject& s, const Performance& performance,
                 int levels, const DetailField& detail, const RealismOptions& o);
}  // namespace

Skin BuildSkin(const IctModel& m, const Subject& s, const ExpressionDef* e, uint64_t take, int levels,
               const DetailField& detail, const RealismOptions& o) {
  const RestFrame rest = MakeRestFrame(m);
  return BuildSkinAt(m, rest, s, MakePerformance(m, rest, s, e, take, o), levels, detail, o);
}

Skin BuildSkinPerformed(const IctModel& m, const Subject& s, const Performance& performance, int levels,
                        const DetailField& detail, const RealismOptions& o) {
  return BuildSkinAt(m, MakeRestFrame(m), s, performance, levels, detail, o);
}

namespace {
Skin BuildSkinAt(const IctModel& m, const RestFrame& rest, const Subject& s, const Performance& performance,
                 int levels, const DetailField& detail, const RealismOptions& o) {
  Skin out;
  out.performance = performance;
  const Performance& p = out.performance;
  Anatomy anatomy;
  if (o.out_of_model_shape) anatomy = MakeAnatomy(m, rest, s);
  // Base mesh, cm: identity, then each blendshape with its regional and asymmetric factors.
  Eigen::MatrixXd x = m.neutral;
  for (int i = 0; i < std::min<int>(static_cast<int>(s.identity.size()), static_cast<int>(m.identity.size())); ++i) {
    x += s.identity[i] * m.identity[i].cast<double>();
  }
  const int nv = m.num_vertices();
  for (const auto& [name, w] : p.weights) {
    auto it = m.expression.find(name);
    if (it == m.expression.end() || w == 0) continue;
    Eigen::VectorXd f = Eigen::VectorXd::Ones(nv);
    auto gi = anatomy.tissue.find(name);
    if (gi != anatomy.tissue.end()) {
      Eigen::MatrixXd g = EvaluateBumps(gi->second, rest.V, rest.N);  // gain along the normal = g n
      for (int v = 0; v < nv; ++v) f[v] = std::clamp(1 + g.row(v).dot(rest.N.row(v)), 0.4, 1.8);
    }
    if (p.asymmetry != 0) {
      for (int v = 0; v < nv; ++v) f[v] *= 1 + p.asymmetry * std::tanh(rest.V(v, 0) / 25.0);
    }
    x += w * (f.asDiagonal() * it->second.cast<double>());
  }
  out.base = x * kMmPerCm;
  if (!p.correctives.empty()) out.base += EvaluateBumps(p.correctives, rest.V, rest.N);
  // The detailed skin: subdivided, out-of-model field at the subdivided rest positions, detail.
  const std::vector<int> skin_tris = m.TrianglesInRange(0, IctRegions::kSkinEnd);
  out.dense = Subdivide(m, out.base, skin_tris, levels);
  if (!anatomy.shape.empty()) {
    DenseMesh rest_dense = Subdivide(m, rest.V, skin_tris, levels);
    out.dense.base +=
        EvaluateBumps(anatomy.shape, rest_dense.base, VertexNormals(rest_dense.base, rest_dense.triangles));
    // The socket per vertex, each eyeball rigidly.
    const int sb = IctRegions::kSkinEnd + 1, se = IctRegions::kMouthSocketEnd;
    out.base.middleRows(sb, se - sb + 1) +=
        EvaluateBumps(anatomy.shape, rest.V.middleRows(sb, se - sb + 1), rest.N.middleRows(sb, se - sb + 1));
    const int e0 = IctRegions::kEyeballLeftBegin, e1 = IctRegions::kEyeballRightEnd, mid = (e0 + e1 + 1) / 2;
    for (auto [a, b] : {std::pair{e0, mid - 1}, std::pair{mid, e1}}) {
      Eigen::MatrixXd D =
          EvaluateBumps(anatomy.shape, rest.V.middleRows(a, b - a + 1), rest.N.middleRows(a, b - a + 1));
      out.base.middleRows(a, b - a + 1).rowwise() += D.colwise().mean();
    }
  }
  Displace(&out.dense, detail, p.weights);
  for (int v = 0; v <= IctRegions::kSkinEnd; ++v) {
    if (out.dense.model_triangle[v] >= 0) out.base.row(v) = out.dense.AtModelVertex(out.dense.base, v);
  }
  // Pose.
  const Eigen::RowVector3d pivot = FaceCentroidMm(m).transpose();
  const Eigen::Matrix3d Rt = p.R.transpose();
  auto pose = [&](Eigen::MatrixXd& P) { P = ((P.rowwise() - pivot) * Rt).rowwise() + (pivot + p.t.transpose()); };
  pose(out.base);
  pose(out.dense.base);
  pose(out.dense.positions);
  out.dense.normals = out.dense.normals * Rt;
  out.performance.pivot = pivot.transpose();
  out.landmarks.resize(68, 3);
  for (int i = 0; i < 68; ++i) {
    const int v = m.landmarks[i];
    out.landmarks.row(i) = out.dense.model_triangle[v] >= 0 ? out.dense.AtModelVertex(out.dense.positions, v)
                                                            : Eigen::RowVector3d(out.base.row(v));
  }
  return out;
}

}  // namespace

}  // namespace facerig::sim
