#include "hw_sim/render/scene.h"

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "common/base/hash.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "common/image/srgb.h"
#include "common/camera/rig_io.h"

namespace facerig::sim {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
Eigen::MatrixXi Rows(const Eigen::MatrixXi& M, const std::vector<int>& rows) {
  Eigen::MatrixXi out(static_cast<int>(rows.size()), M.cols());
  for (size_t i = 0; i < rows.size(); ++i) out.row(static_cast<int>(i)) = M.row(rows[i]);
  return out;
}
}  // namespace

Eigen::Vector3d RigTarget(const IctModel& m) { return FaceCentroidMm(m); }

Scene3d::Scene3d(const IctModel& model, Subject subject, const ExpressionDef* expression, const SceneOptions& o)
    : model_(model), subject_(std::move(subject)), expression_(expression ? expression->name : "neutral") {
  detail_ = std::make_unique<DetailField>(model, subject_, NeutralBaseMm(model, subject_));
  albedo_ = std::make_unique<AlbedoField>(model, subject_, *detail_);
  Skin skin = BuildSkin(model, subject_, expression, o.take, o.levels, *detail_, o.realism);
  take_ = o.take;
  weights_ = std::move(skin.performance.weights);
  pose_R_ = skin.performance.R;
  pose_t_ = skin.performance.t;
  base_ = std::move(skin.base);
  dense_ = std::move(skin.dense);
  landmarks_ = std::move(skin.landmarks);
  mesh_.Append(dense_.positions, dense_.triangles, dense_.triangle_uvs, dense_.uvs, Material::kSkin, &dense_.normals);
  mesh_.shading_normals = VertexNormals(dense_.base, dense_.triangles);
  // Eyeballs and mouth socket at base resolution, in their own vertex blocks.
  auto part = [&](int first, int last, Material mat) {
    std::vector<int> tris = model.TrianglesInRange(first, last);
    Eigen::MatrixXi F = Rows(model.triangles, tris);
    Eigen::MatrixXi FT = Rows(model.triangle_uvs, tris);
    Eigen::MatrixXd V = base_.middleRows(first, last - first + 1);
    F.array() -= first;
    mesh_.Append(V, F, FT, model.uvs, mat);
  };
  part(IctRegions::kEyeballLeftBegin, IctRegions::kEyeballRightEnd, Material::kEyeball);
  part(IctRegions::kSkinEnd + 1, IctRegions::kMouthSocketEnd, Material::kMouth);
  // The eyes and the socket carry no detail: their shading normals are their own.
  mesh_.shading_normals.conservativeResize(mesh_.positions.rows(), 3);
  mesh_.shading_normals.bottomRows(mesh_.positions.rows() - dense_.positions.rows()) =
      mesh_.normals.bottomRows(mesh_.positions.rows() - dense_.positions.rows());
  Lighting lighting;
  const uint64_t take_key = Mix64(subject_.seed ^ Mix64(std::hash<std::string>{}(expression_) ^ Mix64(take_ + 1)));
  for (size_t k = 0; k < lighting.lights.size(); ++k) {
    lighting.lights[k].intensity *= FlashOutput(take_key, static_cast<int>(k), o.photometry);
  }
  const AlbedoField* alb = albedo_.get();
  const DetailField* det = detail_.get();
  renderer_ = std::make_unique<Renderer>(
      &mesh_,
      [alb, det, w = DetailWeights::From(weights_)](double u, double v, double footprint_mm) {
        const AlbedoField::Reflectance r = alb->Sample(u, v, footprint_mm);
        SkinSample s;
        s.albedo = r.albedo;
        s.specular = r.specular;
        s.roughness = r.roughness;
        s.detail_gradient = det->GradientUv(u, v, w, footprint_mm);
        return s;
      },
      lighting);
}

std::vector<std::array<double, 3>> ProjectLandmarks(const Scene3d& s, const RigCamera& cam, const DepthMap* depth) {
  std::vector<std::array<double, 3>> out;
  for (int i = 0; i < 68; ++i) {
    Eigen::Vector2d px;
    double z;
    bool ok = cam.Project(s.landmarks_mm().row(i).transpose(), &px, &z);
    bool visible = ok && px.x() >= 0 && px.y() >= 0 && px.x() < cam.width && px.y() < cam.height;
    if (visible && depth) {
      // Visible when the z-buffer near the pixel holds this surface: within 1 mm plus two pixel
      // footprints (z / fx), so that slopes seen at low resolution still count.
      double tol = 1.0 + 2.0 * z / cam.fx, best = 1e18;
      int x0 = static_cast<int>(std::floor(px.x() - 0.5)), y0 = static_cast<int>(std::floor(px.y() - 0.5));
      for (int yy = y0; yy <= y0 + 1; ++yy) {
        for (int xx = x0; xx <= x0 + 1; ++xx) {
          if (xx >= 0 && yy >= 0 && xx < cam.width && yy < cam.height) best = std::min(best, std::abs(depth->At(xx, yy) - z));
        }
      }
      visible = best < tol;
    }
    out.push_back({px.x(), px.y(), visible ? 1.0 : 0.0});
  }
  return out;
}

namespace {

Status WritePly(const fs::path& file, const DenseMesh& d) {
  std::string out = fmt::format(
      "ply\nformat binary_little_endian 1.0\ncomment facerig hw_sim dense ground truth, millimetres\n"
      "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n"
      "property float nx\nproperty float ny\nproperty float nz\n"
      "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
      d.positions.rows(), d.triangles.rows());
  out.reserve(out.size() + d.positions.rows() * 24 + d.triangles.rows() * 13);
  for (int i = 0; i < d.positions.rows(); ++i) {
    float v[6] = {float(d.positions(i, 0)), float(d.positions(i, 1)), float(d.positions(i, 2)),
                  float(d.normals(i, 0)),   float(d.normals(i, 1)),   float(d.normals(i, 2))};
    out.append(reinterpret_cast<const char*>(v), sizeof v);
  }
  for (int f = 0; f < d.triangles.rows(); ++f) {
    out.push_back(3);
    int32_t t[3] = {d.triangles(f, 0), d.triangles(f, 1), d.triangles(f, 2)};
    out.append(reinterpret_cast<const char*>(t), sizeof t);
  }
  return AtomicWriteFile(file, out);
}

Status WriteObj(const fs::path& file, const Eigen::MatrixXd& V, const IctModel& m) {
  std::string out = "# facerig hw_sim base mesh, ICT FaceKit topology (MIT), millimetres\n";
  for (int i = 0; i < V.rows(); ++i) out += fmt::format("v {:.6f} {:.6f} {:.6f}\n", V(i, 0), V(i, 1), V(i, 2));
  for (int i = 0; i < m.uvs.rows(); ++i) out += fmt::format("vt {:.7f} {:.7f}\n", m.uvs(i, 0), m.uvs(i, 1));
  for (int f = 0; f < m.triangles.rows(); ++f) {
    out += fmt::format("f {}/{} {}/{} {}/{}\n", m.triangles(f, 0) + 1, m.triangle_uvs(f, 0) + 1, m.triangles(f, 1) + 1,
                       m.triangle_uvs(f, 1) + 1, m.triangles(f, 2) + 1, m.triangle_uvs(f, 2) + 1);
  }
  return AtomicWriteFile(file, out);
}

}  // namespace

Status WriteTruth(const Scene3d& s, const IctModel& m, const std::vector<RigCamera>& cams, const fs::path& dir,
                  const TruthOptions& o) {
  FR_RETURN_IF_ERROR(MakeDirsDurable(dir));
  FR_RETURN_IF_ERROR(WriteObj(dir / "mesh_base.obj", s.base_mm(), m));
  if (o.dense_ply) FR_RETURN_IF_ERROR(WritePly(dir / "mesh_dense.ply", s.dense()));
  json l3 = json::array();
  for (int i = 0; i < 68; ++i) l3.push_back({s.landmarks_mm()(i, 0), s.landmarks_mm()(i, 1), s.landmarks_mm()(i, 2)});
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "landmarks3d.json", json{{"unit", "mm"}, {"order", "Multi-PIE 68"},
                                                                     {"landmarks", l3}}.dump(1)));
  json l2 = json::object();
  for (const RigCamera& c : cams) {
    DepthMap depth = s.renderer().Depth(c);
    json pts = json::array();
    for (const auto& p : ProjectLandmarks(s, c, &depth)) pts.push_back({p[0], p[1], p[2] > 0});
    l2[std::to_string(c.index)] = pts;
  }
  FR_RETURN_IF_ERROR(AtomicWriteFile(
      dir / "landmarks2d.json",
      json{{"pixel_convention", "top-left pixel corner at (0,0), its centre at (0.5,0.5); params.json K uses "
                                "centre-at-(0,0): subtract 0.5"},
           {"views", l2}}.dump(1)));
  // Displacement and albedo maps in UV (texel centres; v = 0 is the bottom row as in OBJ).
  const int n = o.texture_size;
  std::vector<uint16_t> disp(static_cast<size_t>(n) * n);
  std::vector<uint8_t> alb(static_cast<size_t>(n) * n * 3);
  const double offset = kTotalMinMm, scale = (kTotalMaxMm - kTotalMinMm) / 65535.0;
  for (int y = 0; y < n; ++y) {
    double v = 1 - (y + 0.5) / n;
    for (int x = 0; x < n; ++x) {
      double u = (x + 0.5) / n;
      double d = s.detail().TotalMm(u, v, s.weights());
      disp[static_cast<size_t>(y) * n + x] = static_cast<uint16_t>(std::clamp(std::lround((d - offset) / scale), 0L, 65535L));
      Eigen::Vector3d a = s.albedo().At(u, v);
      for (int c = 0; c < 3; ++c) {
        const double srgb = LinearToSrgb(a[c]);
        alb[(static_cast<size_t>(y) * n + x) * 3 + c] = static_cast<uint8_t>(std::clamp(std::lround(srgb * 255), 0L, 255L));
      }
    }
  }
  FR_ASSIGN_OR_RETURN(std::string dpng, EncodePngGray16(disp, n, n));
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "displacement.png", dpng));
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "displacement.json",
                                     json{{"unit", "mm"}, {"offset_mm", offset}, {"scale_mm", scale},
                                          {"formula", "d_mm = offset_mm + scale_mm * value"},
                                          {"direction", "along the surface normal, positive outward"},
                                          {"uv_origin", "bottom-left (row 0 is v = 1)"}, {"size", n}}.dump(1)));
  FR_ASSIGN_OR_RETURN(std::string apng, EncodePngRgb8(alb, n, n));
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "albedo.png", apng));
  FR_RETURN_IF_ERROR(WriteParamsJson(dir / "params.json", cams));
  FR_RETURN_IF_ERROR(WriteColmapModel(dir / "colmap", cams));
  json meta = {{"subject", s.subject().id},
               {"seed", s.subject().seed},
               {"age", s.subject().age ? json(*s.subject().age) : json(nullptr)},
               {"gender", s.subject().gender},
               {"expression", s.expression()},
               {"take", s.take()},
               {"blendshape_weights", s.weights()},
               {"head_pose", {{"R", {{s.pose_R()(0, 0), s.pose_R()(0, 1), s.pose_R()(0, 2)},
                                     {s.pose_R()(1, 0), s.pose_R()(1, 1), s.pose_R()(1, 2)},
                                     {s.pose_R()(2, 0), s.pose_R()(2, 1), s.pose_R()(2, 2)}}},
                              {"t_mm", {s.pose_t().x(), s.pose_t().y(), s.pose_t().z()}},
                              {"convention", "X_world = R (X - pivot) + pivot + t, pivot = the generic face centroid"}}},
               {"unit", "mm"},
               {"dense_vertices", s.dense().positions.rows()},
               {"dense_triangles", s.dense().triangles.rows()},
               {"rendered", "skin (detailed), eyeballs and mouth socket (base); teeth, gums, tongue masked"},
               {"source", "ICT FaceKit (MIT), see ICT-FaceKit-LICENSE.txt"}};
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "truth.json", meta.dump(1)));
  auto lic = ReadFile(DefaultIctDir() / "LICENSE");
  if (lic.ok()) FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "ICT-FaceKit-LICENSE.txt", *lic));
  return OkStatus();
}

}  // namespace facerig::sim
