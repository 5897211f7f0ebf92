#include "recon/mesh/mesh.h"

#include <fmt/format.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <fstream>
#include <sstream>

#include "common/base/log.h"
#include "common/fs/atomic_file.h"

namespace facerig::recon {
namespace fs = std::filesystem;

namespace {
struct Traits : public OpenMesh::DefaultTraits {
  typedef OpenMesh::Vec3d Point;
  typedef OpenMesh::Vec3d Normal;
  typedef OpenMesh::Vec2d TexCoord2D;
};
using OMesh = OpenMesh::TriMesh_ArrayKernelT<Traits>;

// What the file declares (PLY header / OBJ lines; polygons counted as fans of triangles), to tell
// what OpenMesh dropped or split. -1 where unknown.
struct Declared {
  long vertices = -1;
  long triangles = -1;
};
Declared DeclaredCounts(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string line;
  std::string ext = path.extension().string();
  Declared d;
  if (ext == ".ply" || ext == ".PLY") {
    while (std::getline(in, line)) {
      if (line.rfind("element vertex", 0) == 0) d.vertices = std::stol(line.substr(14));
      if (line.rfind("element face", 0) == 0) d.triangles = std::stol(line.substr(12));
      if (line.rfind("end_header", 0) == 0) break;
    }
    return d;
  }
  d.vertices = 0;
  d.triangles = 0;
  while (std::getline(in, line)) {
    if (line.size() > 2 && line[0] == 'v' && line[1] == ' ') ++d.vertices;
    if (line.size() > 2 && line[0] == 'f' && line[1] == ' ') {
      std::istringstream ls(line.substr(2));
      std::string tok;
      int k = 0;
      while (ls >> tok) ++k;
      d.triangles += std::max(0, k - 2);
    }
  }
  return d;
}

Status WriteObjText(const fs::path& path, const Mesh& m) {
  std::string out = "# facerig recon mesh, millimetres\n";
  out.reserve(static_cast<size_t>(m.V.rows()) * 40 + static_cast<size_t>(m.F.rows()) * 30);
  for (int i = 0; i < m.V.rows(); ++i) out += fmt::format("v {:.6f} {:.6f} {:.6f}\n", m.V(i, 0), m.V(i, 1), m.V(i, 2));
  if (m.has_uv()) {
    for (int i = 0; i < m.UV.rows(); ++i) out += fmt::format("vt {:.8f} {:.8f}\n", m.UV(i, 0), m.UV(i, 1));
    for (int f = 0; f < m.F.rows(); ++f) {
      out += fmt::format("f {}/{} {}/{} {}/{}\n", m.F(f, 0) + 1, m.FUV(f, 0) + 1, m.F(f, 1) + 1, m.FUV(f, 1) + 1,
                         m.F(f, 2) + 1, m.FUV(f, 2) + 1);
    }
  } else {
    for (int f = 0; f < m.F.rows(); ++f) out += fmt::format("f {} {} {}\n", m.F(f, 0) + 1, m.F(f, 1) + 1, m.F(f, 2) + 1);
  }
  return AtomicWriteFile(path, out);
}
}  // namespace

const char* LengthUnitName(LengthUnit u) {
  switch (u) {
    case LengthUnit::kAuto: return "auto";
    case LengthUnit::kMillimetre: return "mm";
    case LengthUnit::kCentimetre: return "cm";
    case LengthUnit::kMetre: return "m";
  }
  return "?";
}

double BoxDiagonal(const Eigen::MatrixXd& V) {
  if (V.rows() == 0) return 0;
  return (V.colwise().maxCoeff() - V.colwise().minCoeff()).norm();
}

double MillimetresPer(LengthUnit u) {
  return u == LengthUnit::kMetre ? 1000 : u == LengthUnit::kCentimetre ? 10 : 1;
}

LengthUnit GuessUnit(double d) {
  if (d < 3) return LengthUnit::kMetre;        // 0.1 - 1 m
  if (d < 80) return LengthUnit::kCentimetre;  // 10 - 100 cm
  return LengthUnit::kMillimetre;              // 100 - 1000 mm
}

std::vector<int> FirstCornerUvs(const Mesh& m) {
  std::vector<int> uv_of(static_cast<size_t>(m.V.rows()), -1);
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      int& u = uv_of[static_cast<size_t>(m.F(f, k))];
      if (u < 0) u = m.FUV(f, k);
    }
  }
  return uv_of;
}

Status CheckMesh(const Mesh& m, const std::string& what) {
  if (m.V.rows() == 0 || m.F.rows() == 0) return MakeError(ErrorCode::kInvalidArgument, what + ": empty mesh (no faces)");
  if (!m.V.allFinite()) {
    for (int i = 0; i < m.V.rows(); ++i) {
      if (!m.V.row(i).allFinite()) {
        return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: vertex {} has a NaN or infinite coordinate", what, i));
      }
    }
  }
  if (m.F.minCoeff() < 0 || m.F.maxCoeff() >= m.V.rows()) {
    return MakeError(ErrorCode::kInvalidArgument, what + ": a face refers to a vertex that does not exist");
  }
  int degenerate = 0;
  for (int f = 0; f < m.F.rows(); ++f) {
    Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    degenerate += (b - a).cross(c - a).squaredNorm() == 0;
  }
  if (degenerate == m.F.rows()) return MakeError(ErrorCode::kInvalidArgument, what + ": every face is degenerate");
  return OkStatus();
}

Result<Mesh> ReadMesh(const fs::path& path, const ReadOptions& o, ReadInfo* info_out) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return MakeError(ErrorCode::kNotFound, fmt::format("{}: no such file", path.string()));
  std::string ext = path.extension().string();
  if (ext != ".ply" && ext != ".obj" && ext != ".PLY" && ext != ".OBJ") {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: unknown mesh format (PLY or OBJ)", path.string()));
  }
  OMesh om;
  om.request_halfedge_texcoords2D();
  OpenMesh::IO::Options opt;
  opt += OpenMesh::IO::Options::FaceTexCoord;
  if (!OpenMesh::IO::read_mesh(om, path.string(), opt)) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: unreadable mesh file", path.string()));
  }
  ReadInfo info;
  Declared declared = DeclaredCounts(path);
  if (declared.vertices >= 0 && static_cast<long>(om.n_vertices()) < declared.vertices) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}: {} of {} vertices could not be read (NaN, infinite or malformed coordinates)",
                                 path.string(), declared.vertices - static_cast<long>(om.n_vertices()), declared.vertices));
  }
  long split = declared.vertices >= 0 ? static_cast<long>(om.n_vertices()) - declared.vertices : 0;
  long dropped = declared.triangles >= 0 ? declared.triangles - static_cast<long>(om.n_faces()) : 0;
  if (split > 0 || dropped > 0) {
    info.dropped_faces = static_cast<int>(std::max(0L, dropped));
    info.split_vertices = static_cast<int>(std::max(0L, split));
    std::string what = fmt::format("{}: non-manifold ({} vertices had to be split, {} faces dropped)", path.string(),
                                   std::max(0L, split), std::max(0L, dropped));
    if (o.strict_manifold) {
      return MakeError(ErrorCode::kInvalidArgument,
                       what + "; repair the scan, or leave out --strict-manifold to have it repaired as it is read");
    }
    Logger("recon.mesh")->warn("{}: repaired", what);
  }
  Mesh m;
  m.V.resize(static_cast<int>(om.n_vertices()), 3);
  for (auto vh : om.vertices()) {
    const auto& p = om.point(vh);
    m.V.row(vh.idx()) << p[0], p[1], p[2];
  }
  m.F.resize(static_cast<int>(om.n_faces()), 3);
  bool uv = opt.check(OpenMesh::IO::Options::FaceTexCoord);
  if (uv) {
    m.FUV.resize(m.F.rows(), 3);
    m.UV.resize(m.F.rows() * 3, 2);
  }
  for (auto fh : om.faces()) {
    int k = 0;
    for (auto heh : om.fh_range(fh)) {
      if (k >= 3) break;
      m.F(fh.idx(), k) = om.to_vertex_handle(heh).idx();
      if (uv) {
        const auto& t = om.texcoord2D(heh);
        m.UV.row(fh.idx() * 3 + k) << t[0], t[1];
        m.FUV(fh.idx(), k) = fh.idx() * 3 + k;
      }
      ++k;
    }
  }
  if (o.drop_non_finite && !m.V.allFinite()) {
    std::vector<int> remap(m.V.rows(), -1);
    int n = 0;
    for (int i = 0; i < m.V.rows(); ++i) {
      if (m.V.row(i).allFinite()) remap[i] = n++;
    }
    Mesh kept;
    kept.V.resize(n, 3);
    for (int i = 0; i < m.V.rows(); ++i) {
      if (remap[i] >= 0) kept.V.row(remap[i]) = m.V.row(i);
    }
    std::vector<int> faces;
    for (int f = 0; f < m.F.rows(); ++f) {
      if (remap[m.F(f, 0)] >= 0 && remap[m.F(f, 1)] >= 0 && remap[m.F(f, 2)] >= 0) faces.push_back(f);
    }
    kept.F.resize(static_cast<int>(faces.size()), 3);
    if (uv) {
      kept.FUV.resize(kept.F.rows(), 3);
      kept.UV.resize(kept.F.rows() * 3, 2);
    }
    for (int k = 0; k < static_cast<int>(faces.size()); ++k) {
      for (int c = 0; c < 3; ++c) {
        kept.F(k, c) = remap[m.F(faces[k], c)];
        if (uv) {
          kept.UV.row(3 * k + c) = m.UV.row(m.FUV(faces[k], c));
          kept.FUV(k, c) = 3 * k + c;
        }
      }
    }
    info.dropped_non_finite = static_cast<int>(m.V.rows()) - n;
    Logger("recon.mesh")
        ->warn("{}: {} vertices with a NaN or infinite coordinate dropped, with {} faces", path.string(),
               info.dropped_non_finite, m.F.rows() - kept.F.rows());
    m = std::move(kept);
  }
  FR_RETURN_IF_ERROR(CheckMesh(m, path.string()));
  double diag = BoxDiagonal(m.V);
  info.unit = o.unit == LengthUnit::kAuto ? GuessUnit(diag) : o.unit;
  info.scale_to_mm = MillimetresPer(info.unit);
  if (info.scale_to_mm != 1) {
    m.V *= info.scale_to_mm;
    Logger("recon.mesh")->info("{}: read as {} ({}; bounding-box diagonal {:.4g}), scaled x{} to mm", path.string(),
                               LengthUnitName(info.unit), o.unit == LengthUnit::kAuto ? "detected" : "given", diag,
                               info.scale_to_mm);
  }
  if (info_out) *info_out = info;
  return m;
}

Status WriteMesh(const fs::path& path, const Mesh& m) {
  FR_RETURN_IF_ERROR(CheckMesh(m, path.string()));
  std::string ext = path.extension().string();
  if (ext != ".ply" && ext != ".obj") return MakeError(ErrorCode::kInvalidArgument, path.string() + ": write .ply or .obj");
  if (ext == ".obj") return WriteObjText(path, m);
  OMesh om;
  std::vector<OMesh::VertexHandle> vh;
  for (int i = 0; i < m.V.rows(); ++i) vh.push_back(om.add_vertex(OMesh::Point(m.V(i, 0), m.V(i, 1), m.V(i, 2))));
  OpenMesh::IO::Options opt;
  if (ext == ".ply") opt += OpenMesh::IO::Options::Binary;
  if (m.has_uv() && ext == ".obj") {
    om.request_halfedge_texcoords2D();
    opt += OpenMesh::IO::Options::FaceTexCoord;
  }
  for (int f = 0; f < m.F.rows(); ++f) {
    auto fh = om.add_face(vh[m.F(f, 0)], vh[m.F(f, 1)], vh[m.F(f, 2)]);
    if (!fh.is_valid()) return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: face {} is non-manifold", path.string(), f));
    if (opt.check(OpenMesh::IO::Options::FaceTexCoord)) {
      int k = 0;
      for (auto heh : om.fh_range(fh)) {
        // Halfedges of a face start at an arbitrary corner: match by target vertex.
        int v = om.to_vertex_handle(heh).idx();
        for (int c = 0; c < 3; ++c) {
          if (m.F(f, c) == v) om.set_texcoord2D(heh, OMesh::TexCoord2D(m.UV(m.FUV(f, c), 0), m.UV(m.FUV(f, c), 1)));
        }
        ++k;
      }
    }
  }
  FR_RETURN_IF_ERROR(MakeDirsDurable(path.parent_path().empty() ? fs::path(".") : path.parent_path()));
  fs::path tmp = path.parent_path() / (".tmp-" + std::to_string(getpid()) + "-" + path.filename().string());
  if (!OpenMesh::IO::write_mesh(om, tmp.string(), opt, 10)) {
    std::error_code ec;
    fs::remove(tmp, ec);
    return MakeError(ErrorCode::kIo, fmt::format("{}: writing failed (disk full?)", path.string()));
  }
  // Re-commit through AtomicWriteFile so the bytes are fsynced and renamed with the directory synced.
  FR_ASSIGN_OR_RETURN(std::string bytes, ReadFile(tmp));
  std::error_code ec;
  fs::remove(tmp, ec);
  return AtomicWriteFile(path, bytes);
}

}  // namespace facerig::recon
