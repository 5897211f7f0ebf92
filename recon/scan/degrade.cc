#include "recon/scan/degrade.h"

#include <Eigen/Geometry>
#include <Eigen/SparseCholesky>
#include <random>

#include "recon/geom/topology.h"

namespace facerig::recon {


Mesh Degrade(const Mesh& scan, const DegradeOptions& o, std::vector<int>* source_vertex, std::vector<int>* outliers) {
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0, o.noise_sd_mm);
  std::uniform_real_distribution<double> u01(0, 1);
  Eigen::MatrixXd N = VertexNormals(scan.V, scan.F);
  auto removed = [&](const Eigen::Vector3d& p) {
    for (const Hole& h : o.holes) {
      if ((p - h.center_mm).norm() < h.radius_mm) return true;
    }
    for (const Eigen::Vector4d& c : o.crop_planes) {
      if (c.head<3>().dot(p) + c[3] < 0) return true;
    }
    return false;
  };
  std::vector<int> keep_face;
  for (int f = 0; f < scan.F.rows(); ++f) {
    bool out = false;
    for (int k = 0; k < 3; ++k) out = out || removed(scan.V.row(scan.F(f, k)).transpose());
    if (!out) keep_face.push_back(f);
  }
  std::vector<int> new_of(scan.V.rows(), -1), src;
  Mesh m;
  m.F.resize(static_cast<int>(keep_face.size()), 3);
  for (size_t i = 0; i < keep_face.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      int v = scan.F(keep_face[i], k);
      if (new_of[v] < 0) {
        new_of[v] = static_cast<int>(src.size());
        src.push_back(v);
      }
      m.F(static_cast<int>(i), k) = new_of[v];
    }
  }
  m.V.resize(static_cast<int>(src.size()), 3);
  std::vector<int> out_list;
  for (size_t i = 0; i < src.size(); ++i) {
    Eigen::Vector3d p = scan.V.row(src[i]).transpose(), n = N.row(src[i]).transpose();
    double d = o.noise_sd_mm > 0 ? noise(rng) : 0;
    if (u01(rng) < o.outlier_fraction) {
      d += (u01(rng) < 0.5 ? -1 : 1) * (2 + 8 * u01(rng));
      out_list.push_back(static_cast<int>(i));
    }
    m.V.row(static_cast<int>(i)) = (p + d * n).transpose();
  }
  if (source_vertex) *source_vertex = src;
  if (outliers) *outliers = out_list;
  return m;
}

DegradeOptions TypicalDefects(const Eigen::MatrixXd& L, uint64_t seed) {
  DegradeOptions o;
  o.seed = seed;
  Eigen::Vector3d chin = L.row(8).transpose(), right = L.row(0).transpose(), left = L.row(16).transpose();
  Eigen::Vector3d across = (left - right).normalized();
  o.holes.push_back({chin + Eigen::Vector3d(0, -12, -18), 14});
  o.holes.push_back({right - 12 * across + Eigen::Vector3d(0, 0, -22), 12});
  o.holes.push_back({left + 12 * across + Eigen::Vector3d(0, 0, -22), 12});
  o.crop_planes.push_back(Eigen::Vector4d(0, 1, 0, -(chin.y() - 70)));  // keep y >= chin.y - 70
  return o;
}

DegradeOptions FaceScanDefects(const Eigen::MatrixXd& L, uint64_t seed) {
  DegradeOptions o;
  o.seed = seed;
  auto lm = [&](int i) -> Eigen::Vector3d { return L.row(i).transpose(); };
  const Eigen::Vector3d chin = lm(8), brows = 0.5 * (lm(19) + lm(24)), jaw = 0.5 * (lm(0) + lm(16));
  const Eigen::Vector3d x = (lm(16) - lm(0)).normalized();
  const Eigen::Vector3d y = ((brows - chin) - (brows - chin).dot(x) * x).normalized();
  Eigen::Vector3d z = x.cross(y);
  if (z.dot(lm(30) - jaw) < 0) z = -z;  // the nose tip is in front of the jaw ends
  for (int wing : {31, 35}) o.holes.push_back({lm(wing) - 3 * y - 3 * z, 4});
  for (int first : {36, 42}) {
    Eigen::Vector3d eye = Eigen::Vector3d::Zero();
    for (int k = 0; k < 6; ++k) eye += lm(first + k) / 6;
    o.holes.push_back({eye, 5});
  }
  return o;
}

Mesh AddNonManifoldFins(const Mesh& mesh, int count, uint64_t seed) {
  Mesh m = mesh;
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> face(0, static_cast<int>(mesh.F.rows()) - 1);
  const Eigen::MatrixXd N = VertexNormals(mesh.V, mesh.F);
  for (int k = 0; k < count; ++k) {
    const int f = face(rng), a = mesh.F(f, 0), b = mesh.F(f, 1), n = static_cast<int>(m.V.rows());
    const Eigen::Vector3d pa = mesh.V.row(a).transpose(), pb = mesh.V.row(b).transpose(), na = N.row(a).transpose();
    const Eigen::Vector3d mid = 0.5 * (pa + pb), up = 0.5 * na, along = 0.5 * (pb - pa).cross(na).normalized();
    m.V.conservativeResize(n + 2, 3);
    m.V.row(n) = (mid + up + along).transpose();
    m.V.row(n + 1) = (mid + up - along).transpose();
    m.F.conservativeResize(m.F.rows() + 2, 3);
    m.F.row(m.F.rows() - 2) << a, b, n;
    m.F.row(m.F.rows() - 1) << b, a, n + 1;
  }
  return m;
}

Result<Mesh> CapUnseen(const Mesh& scan, const Viewpoints& views, const ObservabilityOptions& options,
                       std::vector<int>* capped) {
  FR_ASSIGN_OR_RETURN(auto seen, ObservedVertices(scan.V, scan.F, views, options));
  const int n = static_cast<int>(scan.V.rows());
  std::vector<int> unknown(n, -1), moved;
  for (int i = 0; i < n; ++i) {
    if (!seen[i]) {
      unknown[i] = static_cast<int>(moved.size());
      moved.push_back(i);
    }
  }
  Mesh out = scan;
  if (capped) *capped = moved;
  if (moved.empty()) return out;
  // Per unknown vertex: deg x_i - sum_(unknown j) x_j = sum_(seen j) x_j, with
  // eps (x_i - x0_i) added so that a part with no seen rim keeps its place.
  const Eigen::MatrixXi edges = UniqueEdges(scan.F);
  const int m = static_cast<int>(moved.size());
  constexpr double kEps = 1e-6;
  std::vector<Eigen::Triplet<double>> trip;
  Eigen::VectorXd diag = Eigen::VectorXd::Constant(m, kEps);
  Eigen::MatrixXd rhs(m, 3);
  for (int k = 0; k < m; ++k) rhs.row(k) = kEps * scan.V.row(moved[k]);
  for (Eigen::Index e = 0; e < edges.rows(); ++e) {
    const int a = edges(e, 0), b = edges(e, 1);
    const int ua = unknown[a], ub = unknown[b];
    if (ua < 0 && ub < 0) continue;
    if (ua >= 0) diag[ua] += 1;
    if (ub >= 0) diag[ub] += 1;
    if (ua >= 0 && ub >= 0) {
      trip.emplace_back(ua, ub, -1.0);
      trip.emplace_back(ub, ua, -1.0);
    } else if (ua >= 0) {
      rhs.row(ua) += scan.V.row(b);
    } else {
      rhs.row(ub) += scan.V.row(a);
    }
  }
  for (int k = 0; k < m; ++k) trip.emplace_back(k, k, diag[k]);
  Eigen::SparseMatrix<double> L(m, m);
  L.setFromTriplets(trip.begin(), trip.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(L);
  if (solver.info() != Eigen::Success) return MakeError(ErrorCode::kInternal, "cap: the membrane solve failed");
  const Eigen::MatrixXd X = solver.solve(rhs);
  for (int k = 0; k < m; ++k) out.V.row(moved[k]) = X.row(k);
  return out;
}

}  // namespace facerig::recon
