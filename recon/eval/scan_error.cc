#include "recon/eval/scan_error.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <unordered_map>

#include "common/base/parallel.h"
#include "common/camera/rig_io.h"
#include "recon/geom/surface_index.h"
#include "recon/geom/topology.h"
#include "recon/mesh/mesh.h"

namespace facerig::recon {
namespace {

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  size_t k = std::min(v.size() - 1, size_t(q * double(v.size())));
  std::nth_element(v.begin(), v.begin() + long(k), v.end());
  return v[k];
}

// Nearest of `points` (#P by 3) to q, by a uniform grid of `cell` mm (searched ring by ring).
class PointGrid {
 public:
  PointGrid(const Eigen::MatrixXd& P, double cell) : P_(P), cell_(cell) {
    for (int i = 0; i < P.rows(); ++i) grid_[Key(Cell(P.row(i).transpose()))].push_back(i);
  }
  int Nearest(const Eigen::Vector3d& q, int max_rings) const {
    Eigen::Vector3i c = Cell(q);
    int best = -1;
    double best_d = 1e300;
    for (int ring = 0; ring <= max_rings; ++ring) {
      for (int dx = -ring; dx <= ring; ++dx)
        for (int dy = -ring; dy <= ring; ++dy)
          for (int dz = -ring; dz <= ring; ++dz) {
            if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) != ring) continue;
            auto it = grid_.find(Key(c + Eigen::Vector3i(dx, dy, dz)));
            if (it == grid_.end()) continue;
            for (int i : it->second) {
              double d = (P_.row(i).transpose() - q).squaredNorm();
              if (d < best_d) best_d = d, best = i;
            }
          }
      if (best >= 0 && std::sqrt(best_d) <= ring * cell_) break;  // no closer point in outer rings
    }
    return best;
  }

 private:
  Eigen::Vector3i Cell(const Eigen::Vector3d& p) const { return (p / cell_).array().floor().cast<int>(); }
  static int64_t Key(const Eigen::Vector3i& c) {
    return (int64_t(c.x()) * 73856093) ^ (int64_t(c.y()) * 19349663) ^ (int64_t(c.z()) * 83492791);
  }
  const Eigen::MatrixXd& P_;
  double cell_;
  std::unordered_map<int64_t, std::vector<int>> grid_;
};

}  // namespace

std::vector<char> TruthObservability(const Eigen::MatrixXd& V, const Eigen::MatrixXd& N,
                                     const std::vector<RigCamera>& cams, const Eigen::MatrixXd& occluder_V,
                                     const Eigen::MatrixXi& occluder_F, int min_views) {
  SurfaceIndex occ(occluder_V, occluder_F);
  std::vector<char> out(V.rows(), 0);
  ParallelFor(int(V.rows()), [&](int i) {
    Eigen::Vector3d x = V.row(i).transpose();
    int seen = 0;
    for (const auto& c : cams) {
      Eigen::Vector2d px;
      double z = 0;
      if (!c.Project(x, &px, &z) || px.x() < 0 || px.y() < 0 || px.x() >= c.width || px.y() >= c.height) continue;
      Eigen::Vector3d o = c.Center();
      Eigen::Vector3d d = x - o;
      if (N.row(i).dot(-d) <= 0) continue;
      SurfacePoint hit = occ.Ray(o, d, 0.0, 1.0);
      if (hit.found && (1.0 - hit.distance) * d.norm() > 0.2) continue;
      if (++seen >= min_views) break;
    }
    out[i] = seen >= min_views;
  });
  return out;
}

nlohmann::json ScanError::ToJson() const {
  return {{"accuracy_mm", {{"median", accuracy_median_mm}, {"p90", accuracy_p90_mm}, {"mean", accuracy_mean_mm}}},
          {"completeness",
           {{"median_mm", completeness_median_mm},
            {"fraction", completeness_fraction},
            {"area_mm2", completeness_area_mm2}}},
          {"overall_mm", overall_mm},
          {"scan_points", scan_points},
          {"truth_points", truth_points}};
}

Result<ScanError> CompareScanToTruth(const Template& tmpl, const Eigen::MatrixXd& scan_V, const Eigen::MatrixXi& scan_F,
                                     const Eigen::MatrixXd& truth_V, const Eigen::MatrixXi& truth_F,
                                     const Eigen::MatrixXd& truth_base, const std::vector<char>& observed,
                                     const ScanErrorOptions& o) {
  if (!observed.empty() && observed.size() != size_t(truth_V.rows()))
    return MakeError(ErrorCode::kInvalidArgument, "scan error: the observability mask does not match the truth mesh");
  const int nt = tmpl.num_vertices();
  if (truth_base.rows() < nt || truth_base.cols() != 3)
    return MakeError(ErrorCode::kInvalidArgument,
                     "scan error: the truth base mesh has fewer vertices than the template");
  if (scan_F.rows() == 0 || truth_F.rows() == 0)
    return MakeError(ErrorCode::kInvalidArgument, "scan error: empty mesh");
  Eigen::MatrixXd base = truth_base.topRows(nt);
  PointGrid grid(base, 5.0);
  // Face-region flags of the truth vertices.
  std::vector<char> face(truth_V.rows());
  ParallelFor(int(truth_V.rows()), [&](int i) {
    int b = grid.Nearest(truth_V.row(i).transpose(), 6);
    face[i] = b >= 0 && tmpl.InFace(b);
  });
  SurfaceIndex truth(truth_V, truth_F);
  SurfaceIndex scan(scan_V, scan_F);
  std::vector<double> acc(scan_V.rows(), -1);
  ParallelFor(int(scan_V.rows()), [&](int i) {
    SurfacePoint p = truth.Closest(scan_V.row(i).transpose(), o.max_distance_mm);
    double d = p.found ? p.distance : o.max_distance_mm;
    // In the face region if the closest truth triangle's corners are.
    bool in = p.found && face[truth_F(p.triangle, 0)] && face[truth_F(p.triangle, 1)] && face[truth_F(p.triangle, 2)];
    acc[i] = in ? d : -1;
  });
  std::vector<double> all_comp(truth_V.rows(), -1);
  ParallelFor(int(truth_V.rows()), [&](int i) {
    if (!face[i] || (!observed.empty() && !observed[i])) return;
    SurfacePoint p = scan.Closest(truth_V.row(i).transpose(), o.max_distance_mm);
    all_comp[i] = p.found ? p.distance : o.max_distance_mm;
  });
  // Vertex areas of the truth.
  Eigen::VectorXd area = Eigen::VectorXd::Zero(truth_V.rows());
  for (int f = 0; f < truth_F.rows(); ++f) {
    Eigen::Vector3d a0 = truth_V.row(truth_F(f, 0)), a1 = truth_V.row(truth_F(f, 1)), a2 = truth_V.row(truth_F(f, 2));
    double third = (a1 - a0).cross(a2 - a0).norm() / 6.0;
    for (int k = 0; k < 3; ++k) area(truth_F(f, k)) += third;
  }
  std::vector<double> a;
  for (double d : acc)
    if (d >= 0) a.push_back(d);
  std::vector<std::pair<double, double>> comp_w;  // (distance, area)
  double total_area = 0, covered_area = 0;
  for (int i = 0; i < truth_V.rows(); ++i) {
    if (all_comp[i] < 0) continue;
    comp_w.push_back({all_comp[i], area(i)});
    total_area += area(i);
    if (all_comp[i] <= o.complete_within_mm) covered_area += area(i);
  }
  ScanError e;
  e.scan_points = int(a.size());
  e.truth_points = int(comp_w.size());
  if (a.empty() || comp_w.empty())
    return MakeError(ErrorCode::kFailedPrecondition, "scan error: the scan misses the face region");
  e.accuracy_median_mm = Quantile(a, 0.5);
  e.accuracy_p90_mm = Quantile(a, 0.9);
  double s = 0;
  for (double d : a) s += d;
  e.accuracy_mean_mm = s / double(a.size());
  std::sort(comp_w.begin(), comp_w.end());
  double acc_area = 0;
  for (const auto& [d, w] : comp_w) {
    acc_area += w;
    if (acc_area >= 0.5 * total_area) {
      e.completeness_median_mm = d;
      break;
    }
  }
  e.completeness_fraction = total_area > 0 ? covered_area / total_area : 0.0;
  e.completeness_area_mm2 = total_area;
  e.overall_mm = 0.5 * (e.accuracy_median_mm + e.completeness_median_mm);
  return e;
}

double FrontalFootprintMm(const std::vector<RigCamera>& cams, const Eigen::Vector3d& centre) {
  double sum = 0;
  int n = 0;
  for (const auto& c : cams) {
    if (c.name.empty() || c.name[0] != 'F' || c.fx <= 0) continue;
    sum += (c.Center() - centre).norm() / c.fx;
    ++n;
  }
  return n ? sum / n : 0.0;
}

bool ScanTruthReport::Within() const {
  return error.accuracy_median_mm <= bars.accuracy_median_fp * footprint_mm &&
         error.accuracy_p90_mm <= bars.accuracy_p90_fp * footprint_mm &&
         error.completeness_fraction >= bars.min_completeness;
}

nlohmann::json ScanTruthReport::ToJson() const {
  nlohmann::json j = error.ToJson();
  j["footprint_mm"] = footprint_mm;
  j["bars"] = {{"accuracy_median_mm", bars.accuracy_median_fp * footprint_mm},
               {"accuracy_p90_mm", bars.accuracy_p90_fp * footprint_mm},
               {"complete_within_mm", bars.complete_within_fp * footprint_mm},
               {"min_completeness", bars.min_completeness}};
  j["within_bars"] = Within();
  return j;
}

Result<ScanTruthReport> CompareScanToTruthFolder(const Template& tmpl, const Eigen::MatrixXd& scan_V,
                                                 const Eigen::MatrixXi& scan_F, const std::filesystem::path& truth_dir,
                                                 const ScanBars& bars) {
  auto dense = ReadMesh(truth_dir / "mesh_dense.ply", {});
  if (!dense.ok()) return dense.error().WithContext("scan error: truth dense mesh");
  auto base = ReadMesh(truth_dir / "mesh_base.obj", {});
  if (!base.ok()) return base.error().WithContext("scan error: truth base mesh");
  auto cams = ReadParamsJson(truth_dir / "params.json");
  if (!cams.ok()) return cams.error().WithContext("scan error: truth cameras");
  ScanTruthReport r;
  r.bars = bars;
  // The face's centroid: the dense truth vertices nearest the template's face region, via the base.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  int nf = 0;
  for (int i = 0; i < std::min<int>(tmpl.num_vertices(), int(base->V.rows())); ++i) {
    if (!tmpl.InFace(i)) continue;
    centre += base->V.row(i).transpose();
    ++nf;
  }
  if (nf == 0) return MakeError(ErrorCode::kInvalidArgument, "scan error: the truth base mesh has no face region");
  centre /= nf;
  r.footprint_mm = FrontalFootprintMm(*cams, centre);
  if (r.footprint_mm <= 0)
    return MakeError(ErrorCode::kInvalidArgument, "scan error: no frontal (F..) camera in the truth's params.json");
  Eigen::MatrixXd N = VertexNormals(dense->V, dense->F);
  std::vector<char> observed = TruthObservability(dense->V, N, *cams, dense->V, dense->F, 2);
  ScanErrorOptions eo;
  eo.complete_within_mm = bars.complete_within_fp * r.footprint_mm;
  FR_ASSIGN_OR_RETURN(r.error, CompareScanToTruth(tmpl, scan_V, scan_F, dense->V, dense->F, base->V, observed, eo));
  return r;
}

}  // namespace facerig::recon
