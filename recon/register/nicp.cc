#include "recon/register/nicp.h"

#include <fmt/format.h>

#include <Eigen/CholmodSupport>
#include <Eigen/Sparse>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>

#include "common/base/parallel.h"
#include "recon/geom/topology.h"
#include "recon/register/deformation_graph.h"

namespace facerig::recon {

Status NicpOptions::Check() const {
  if (stiffness.empty()) return MakeError(ErrorCode::kInvalidArgument, "nicp: empty stiffness schedule");
  for (size_t i = 0; i < stiffness.size(); ++i) {
    if (!(stiffness[i] > 0)) return MakeError(ErrorCode::kInvalidArgument, "nicp: stiffness must be > 0");
    if (i > 0 && stiffness[i] > stiffness[i - 1]) {
      return MakeError(ErrorCode::kInvalidArgument, "nicp: the stiffness schedule must decrease");
    }
  }
  if (!(gamma > 0) || !(length_scale_mm > 0) || landmark_weight < 0 || landmark_final < 0 || !(tangent_anchor >= 0) ||
      max_iterations < 1 || !(converge_mm > 0) || graph_levels < 0 || refactor_iterations < 0 ||
      !(solve_tolerance > 0) || !(solve_tolerance < 1) || !(max_distance_mm > 0) || !(max_normal_angle_deg > 0) ||
      !(robust_scale_mm >= 0) || !(robust_scale_final_mm >= 0) ||
      ((robust_scale_mm > 0) != (robust_scale_final_mm > 0))) {
    return MakeError(ErrorCode::kInvalidArgument, "nicp: options out of range");
  }
  if (graph_levels > 0) {
    FR_RETURN_IF_ERROR(graph.Check());
  }
  if (vertex_level == VertexLevel::kDisplacement && !(displacement_stiffness > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "nicp: displacement_stiffness must be > 0");
  }
  return OkStatus();
}

const char* VertexLevelName(VertexLevel v) {
  switch (v) {
    case VertexLevel::kDisplacement:
      return "displacement";
    case VertexLevel::kAffine:
      return "affine";
  }
  return "?";
}

void FindCorrespondences(const Eigen::MatrixXd& V, const Eigen::MatrixXd& normals, const SurfaceIndex& scan,
                         const NicpOptions& o, Eigen::MatrixXd* targets, std::vector<char>* accepted,
                         Eigen::VectorXd* distance, std::vector<int>* triangles) {
  const int n = static_cast<int>(V.rows());
  targets->resize(n, 3);
  accepted->assign(n, 0);
  distance->setConstant(n, -1);
  if (triangles && static_cast<int>(triangles->size()) != n) triangles->assign(n, -1);
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180);
  ParallelFor(
      n,
      [&](int i) {
        SurfacePoint s = scan.Closest(V.row(i).transpose(), o.max_distance_mm, triangles ? (*triangles)[i] : -1);
        if (triangles) (*triangles)[i] = s.found ? s.triangle : -1;
        if (!s.found) {
          targets->row(i) = V.row(i);
          return;
        }
        targets->row(i) = s.point.transpose();
        (*distance)[i] = s.distance;
        bool ok = normals.row(i).dot(s.normal) >= cos_max && !(o.reject_boundary && s.on_boundary);
        (*accepted)[i] = ok;
      },
      o.threads);
}

namespace {
using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Conjugate gradients on A X = B (A SPD, #m by #m; B, X #m by k, one independent CG per column), from
// the X given, preconditioned by the factor of a nearby matrix. Every column stops at
// |B - A X| <= tolerance |B|. Returns the iterations when every column converged within `max_iterations`,
// else minus the iterations spent (X is then left at the last iterate; the caller solves directly).
template <typename Factor>
int PreconditionedCg(const Eigen::SparseMatrix<double>& A, const Factor& P, const Eigen::MatrixXd& B, double tolerance,
                     int max_iterations, Eigen::MatrixXd* X) {
  const Eigen::Index k = B.cols();
  if (X->rows() != B.rows() || X->cols() != k) return 0;
  Eigen::MatrixXd R = B - A * *X;
  Eigen::ArrayXd goal(k), rz(k);
  for (Eigen::Index c = 0; c < k; ++c) goal[c] = tolerance * std::max(B.col(c).norm(), 1e-300);
  auto converged = [&]() {
    for (Eigen::Index c = 0; c < k; ++c) {
      if (R.col(c).norm() > goal[c]) return false;
    }
    return true;
  };
  if (converged()) return 1;
  Eigen::MatrixXd Z = P.solve(R);
  Eigen::MatrixXd D = Z;
  for (Eigen::Index c = 0; c < k; ++c) rz[c] = R.col(c).dot(Z.col(c));
  for (int it = 1; it <= max_iterations; ++it) {
    const Eigen::MatrixXd Q = A * D;
    for (Eigen::Index c = 0; c < k; ++c) {
      const double dq = D.col(c).dot(Q.col(c));
      if (!(dq > 0)) continue;  // this column is solved (or A is not SPD along it)
      const double a = rz[c] / dq;
      X->col(c) += a * D.col(c);
      R.col(c) -= a * Q.col(c);
    }
    if (converged()) return it;
    Z = P.solve(R);
    for (Eigen::Index c = 0; c < k; ++c) {
      const double rz_new = R.col(c).dot(Z.col(c));
      const double b = rz[c] > 0 ? rz_new / rz[c] : 0.0;
      D.col(c) = Z.col(c) + b * D.col(c);
      rz[c] = rz_new;
    }
  }
  return -max_iterations;
}

// One way of solving the levels: the unknowns are one affine map (4 by 3) per unit, a vertex of the
// template or a node of a deformation graph. J (#n by 4m) maps the stacked maps X (#4m by 3) to the
// vertices' normalised positions, row i = sum_k phi_ik (e_k (x) [v_i 1]); K (#4m by 4m) is the
// stiffness sum over the units' edges of |G (X_a - X_b)|_F^2 without alpha.
// A = J^T diag(c) J + alpha K + hold keeps one pattern, so it is assembled in place: its values are
// alpha K + hold (precomputed, aligned with A's storage) plus each vertex's c_i (phi phi^T) (x) (d d^T),
// the 4 by 4 blocks of its units' pairs written at precomputed offsets (no sparse product per step).
struct SolveBasis {
  Eigen::SparseMatrix<double> J, JT;
  Eigen::SparseMatrix<double> A;          // #4m by #4m, both triangles: the pattern; values set by Assemble
  Eigen::VectorXd k_values, hold_values;  // K's and the hold's values in A's storage order
  // Per vertex i, in binding order: its units' positions (order applied) and weights, and for every
  // pair (p, q) of its units and column a of unit p's block, the offset in A's values of the entry
  // (row 4 unit_q, column 4 unit_p + a); rows 4 unit_q + b follow it.
  std::vector<int> vertex_begin;  // #n + 1 into units/phi
  std::vector<int> units;
  std::vector<double> phi;
  std::vector<int> offset_begin;  // #n + 1 into offsets
  std::vector<int> offsets;
  Eigen::MatrixXd hold_rhs;  // #4m by 3: hold times every unit's map at the identity
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> solver;
  bool analysed = false;
  // A's values for the per-vertex weights c (#n) and stiffness alpha; D #n by 4 (homogeneous, normalised).
  void Assemble(const Eigen::MatrixXd& D, const Eigen::VectorXd& c, double alpha) {
    Eigen::Map<Eigen::VectorXd> values(A.valuePtr(), A.nonZeros());
    values = alpha * k_values + hold_values;
    double* v = A.valuePtr();
    const int n = static_cast<int>(D.rows());
    for (int i = 0; i < n; ++i) {
      const int b0 = vertex_begin[i], nb = vertex_begin[i + 1] - b0;
      const Eigen::Vector4d d = D.row(i).transpose();
      const Eigen::Matrix4d dd = c[i] * d * d.transpose();
      const int* off = offsets.data() + offset_begin[i];
      for (int p = 0; p < nb; ++p) {
        for (int q = 0; q < nb; ++q) {
          const double w = phi[b0 + p] * phi[b0 + q];
          for (int a = 0; a < 4; ++a, ++off) {
            double* col = v + *off;
            for (int bb = 0; bb < 4; ++bb) col[bb] += w * dd(bb, a);
          }
        }
      }
    }
  }
};

// A fill-reducing order of the units: CHOLMOD's analysis (METIS nested dissection, then the
// elimination tree's postorder) of the #m by #m pattern of the units' edges. The 4m by 4m system is
// then built in that order (each unit's 4 unknowns together) and factorised without a reordering of
// its own: the ordering of a 4 times larger graph costs about as much as a factorisation. Returns the
// position of each unit, or an empty vector when CHOLMOD cannot order it.
std::vector<int> UnitOrder(int units, const Eigen::MatrixXi& edges, cholmod_common* cm) {
  std::vector<Eigen::Triplet<double>> T;
  for (int k = 0; k < units; ++k) T.emplace_back(k, k, 1.0);
  for (int e = 0; e < edges.rows(); ++e) {
    T.emplace_back(std::min(edges(e, 0), edges(e, 1)), std::max(edges(e, 0), edges(e, 1)), 1.0);
  }
  Eigen::SparseMatrix<double> P(units, units);
  P.setFromTriplets(T.begin(), T.end());
  P.makeCompressed();
  cholmod_sparse S = Eigen::viewAsCholmod(P);
  S.stype = 1;  // the upper triangle of a symmetric matrix
  cm->nmethods = 1;
  cm->method[0].ordering = CHOLMOD_METIS;
  cholmod_factor* L = cholmod_analyze(&S, cm);
  if (!L || cm->status < CHOLMOD_OK) {
    cm->nmethods = 0;  // METIS missing from this CHOLMOD build: its default choice
    if (L) cholmod_free_factor(&L, cm);
    L = cholmod_analyze(&S, cm);
  }
  std::vector<int> position;
  if (L && L->Perm) {
    const int* perm = static_cast<const int*>(L->Perm);
    position.assign(units, 0);
    for (int k = 0; k < units; ++k) position[perm[k]] = k;
  }
  if (L) cholmod_free_factor(&L, cm);
  cm->nmethods = 1;
  cm->method[0].ordering = CHOLMOD_NATURAL;
  return position;
}

constexpr double kHold = 1e-9;

void MakeBasis(const Eigen::MatrixXd& D, const std::vector<std::vector<std::pair<int, double>>>& binding, int units,
               const Eigen::MatrixXi& unit_edges, double g2, SolveBasis* b) {
  const int n = static_cast<int>(D.rows());
  std::vector<int> order = UnitOrder(units, unit_edges, &b->solver.cholmod());
  if (order.empty()) {  // the system's own ordering by CHOLMOD's default
    b->solver.cholmod().nmethods = 0;
    order.resize(units);
    for (int k = 0; k < units; ++k) order[k] = k;
  }
  Eigen::MatrixXi edges(unit_edges.rows(), 2);
  for (int e = 0; e < unit_edges.rows(); ++e) {
    edges(e, 0) = order[unit_edges(e, 0)];
    edges(e, 1) = order[unit_edges(e, 1)];
  }
  std::vector<Eigen::Triplet<double>> T;
  for (int i = 0; i < n; ++i) {
    for (const auto& [k, phi] : binding[i]) {
      for (int a = 0; a < 4; ++a) T.emplace_back(i, 4 * order[k] + a, phi * D(i, a));
    }
  }
  b->J.resize(n, 4 * units);
  b->J.setFromTriplets(T.begin(), T.end());
  b->JT = b->J.transpose();
  // A's pattern: the units sharing a vertex couple by full 4 by 4 blocks (J^T J), stiffness
  // neighbours by the blocks' diagonals (K = edges' Laplacian (x) G^2), every unit with itself.
  b->vertex_begin.assign(1, 0);
  b->units.clear();
  b->phi.clear();
  std::vector<std::vector<int>> shared(units);  // per unit: the units it shares a vertex with
  for (int k = 0; k < units; ++k) shared[k].push_back(k);
  for (int i = 0; i < n; ++i) {
    for (const auto& [k, phi] : binding[i]) {
      b->units.push_back(order[k]);
      b->phi.push_back(phi);
    }
    b->vertex_begin.push_back(static_cast<int>(b->units.size()));
    for (int p = b->vertex_begin[i]; p < b->vertex_begin[i + 1]; ++p) {
      for (int q = b->vertex_begin[i]; q < b->vertex_begin[i + 1]; ++q) shared[b->units[p]].push_back(b->units[q]);
    }
  }
  std::vector<std::vector<int>> rows(4 * units);  // per column of A, its row indices
  for (int k = 0; k < units; ++k) {
    for (int l : shared[k]) {
      for (int a = 0; a < 4; ++a) {
        for (int r = 0; r < 4; ++r) rows[4 * k + a].push_back(4 * l + r);
      }
    }
  }
  for (int e = 0; e < edges.rows(); ++e) {
    const int i = edges(e, 0), j = edges(e, 1);
    for (int a = 0; a < 4; ++a) {
      rows[4 * i + a].push_back(4 * j + a);
      rows[4 * j + a].push_back(4 * i + a);
    }
  }
  b->A.resize(4 * units, 4 * units);
  int nnz = 0;
  for (auto& c : rows) {
    std::sort(c.begin(), c.end());
    c.erase(std::unique(c.begin(), c.end()), c.end());
    nnz += static_cast<int>(c.size());
  }
  b->A.resizeNonZeros(nnz);
  int at = 0;
  for (int j = 0; j < 4 * units; ++j) {
    b->A.outerIndexPtr()[j] = at;
    for (int r : rows[j]) b->A.innerIndexPtr()[at++] = r;
  }
  b->A.outerIndexPtr()[4 * units] = at;
  rows = {};
  // Where the entry (row, column) is in A's values.
  auto offset = [&](int row, int col) {
    const int* begin = b->A.innerIndexPtr() + b->A.outerIndexPtr()[col];
    const int* end = b->A.innerIndexPtr() + b->A.outerIndexPtr()[col + 1];
    return b->A.outerIndexPtr()[col] + static_cast<int>(std::lower_bound(begin, end, row) - begin);
  };
  b->offset_begin.assign(1, 0);
  b->offsets.clear();
  for (int i = 0; i < n; ++i) {
    for (int p = b->vertex_begin[i]; p < b->vertex_begin[i + 1]; ++p) {
      for (int q = b->vertex_begin[i]; q < b->vertex_begin[i + 1]; ++q) {
        for (int a = 0; a < 4; ++a) b->offsets.push_back(offset(4 * b->units[q], 4 * b->units[p] + a));
      }
    }
    b->offset_begin.push_back(static_cast<int>(b->offsets.size()));
  }
  // The stiffness sum over the units' edges of |G (X_a - X_b)|_F^2, G^2 = diag(1, 1, 1, g2), and a pull
  // of kHold = 1e-9 (against data weights of about 1) of every map towards the identity: it keeps the
  // system positive definite where a unit's vertices neither see the scan nor span its map (a graph
  // node on a curve of vertices, a patch of the template off the scan) and moves nothing measurably.
  b->k_values = Eigen::VectorXd::Zero(b->A.nonZeros());
  b->hold_values = Eigen::VectorXd::Zero(b->A.nonZeros());
  for (int e = 0; e < edges.rows(); ++e) {
    const int i = edges(e, 0), j = edges(e, 1);
    for (int k = 0; k < 4; ++k) {
      const double g = k == 3 ? g2 : 1.0;
      b->k_values[offset(4 * j + k, 4 * i + k)] -= g;
      b->k_values[offset(4 * i + k, 4 * j + k)] -= g;
      b->k_values[offset(4 * i + k, 4 * i + k)] += g;
      b->k_values[offset(4 * j + k, 4 * j + k)] += g;
    }
  }
  for (int k = 0; k < units; ++k) {
    for (int a = 0; a < 4; ++a) b->hold_values[offset(4 * k + a, 4 * k + a)] = kHold;
  }
  b->hold_rhs = Eigen::MatrixXd::Zero(4 * units, 3);
  for (int k = 0; k < units; ++k) b->hold_rhs.block<3, 3>(4 * k, 0).diagonal().setConstant(kHold);
}
// The displacement levels' system (diag(c) + alpha' L + hold) delta = Y - diag(c) g: the mesh's graph
// Laplacian L in a fixed pattern (with the diagonal), assembled in place each step, factorised each step
// (CHOLMOD, its ordering once).
struct DisplacementBasis {
  Eigen::SparseMatrix<double> A;                                    // #n by #n, both triangles
  Eigen::VectorXd l_values;                                         // L's values in A's storage order
  std::vector<int> diagonal;                                        // per vertex, the offset of A(i, i) in A's values
  Eigen::CholmodSimplicialLLT<Eigen::SparseMatrix<double>> solver;  // a sparse Laplacian: simplicial beats supernodal
  bool analysed = false;
  void Make(int n, const Eigen::MatrixXi& edges) {
    std::vector<Eigen::Triplet<double>> T;
    T.reserve(n + 4 * edges.rows());
    for (int i = 0; i < n; ++i) T.emplace_back(i, i, 0.0);
    for (int e = 0; e < edges.rows(); ++e) {
      const int a = edges(e, 0), b = edges(e, 1);
      T.emplace_back(a, a, 1.0);
      T.emplace_back(b, b, 1.0);
      T.emplace_back(a, b, -1.0);
      T.emplace_back(b, a, -1.0);
    }
    A.resize(n, n);
    A.setFromTriplets(T.begin(), T.end());
    A.makeCompressed();
    l_values = Eigen::Map<const Eigen::VectorXd>(A.valuePtr(), A.nonZeros());
    diagonal.assign(n, -1);
    for (int j = 0; j < n; ++j) {
      for (int k = A.outerIndexPtr()[j]; k < A.outerIndexPtr()[j + 1]; ++k) {
        if (A.innerIndexPtr()[k] == j) diagonal[j] = k;
      }
    }
  }
  void Assemble(const Eigen::VectorXd& c, double alpha) {
    Eigen::Map<Eigen::VectorXd> values(A.valuePtr(), A.nonZeros());
    values = alpha * l_values;
    for (int i = 0; i < static_cast<int>(diagonal.size()); ++i) values[diagonal[i]] += c[i] + kHold;
  }
};
}  // namespace

Result<NicpResult> NonRigidIcp(const NicpInput& in, const NicpOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  if (!in.V || !in.F || !in.scan) return MakeError(ErrorCode::kInvalidArgument, "nicp: missing input");
  const Eigen::MatrixXd& V0 = *in.V;
  const int n = static_cast<int>(V0.rows());
  const int L = static_cast<int>(in.landmark_vertices.size());
  if (in.landmark_targets.rows() != L) return MakeError(ErrorCode::kInvalidArgument, "nicp: landmark count mismatch");
  Eigen::VectorXd region = in.vertex_weight.size() == n ? in.vertex_weight : Eigen::VectorXd::Ones(n);
  Eigen::VectorXd lw = in.landmark_weights.size() == L ? in.landmark_weights : Eigen::VectorXd::Ones(L);

  // Normalised homogeneous template coordinates.
  const Eigen::RowVector3d centroid = V0.colwise().mean();
  const double s = o.length_scale_mm;
  Eigen::MatrixXd D(n, 4);
  D.leftCols(3) = (V0.rowwise() - centroid) / s;
  D.col(3).setOnes();
  const double g2 = o.gamma * o.gamma;

  NicpResult r;
  r.vertex_level = o.vertex_level;
  const int levels = static_cast<int>(o.stiffness.size());
  const int graph_levels = std::min(o.graph_levels, levels);
  // The bases: the deformation graph's for the first graph_levels levels, the vertices' for the rest.
  SolveBasis graph, vertices;
  double graph_alpha_scale = 1.0;
  auto t_setup = Clock::now();
  const Eigen::MatrixXi mesh_edges = UniqueEdges(*in.F);
  // The deformation graph (geodesic sampling and binding, plain C++) is built on a second thread while
  // this one makes the per-vertex system (the affine basis and its METIS ordering, or the displacement
  // Laplacian); the graph basis's ordering then runs here, never beside the other's.
  std::future<Result<DeformationGraph>> graph_build;
  if (graph_levels > 0) {
    graph_build = std::async(std::launch::async, [&] { return BuildDeformationGraph(V0, *in.F, o.graph); });
  }
  const bool displacement = o.vertex_level == VertexLevel::kDisplacement;
  DisplacementBasis displacements;
  if (graph_levels < levels && displacement) displacements.Make(n, mesh_edges);
  if (graph_levels < levels && !displacement) {
    std::vector<std::vector<std::pair<int, double>>> own(n);
    for (int i = 0; i < n; ++i) own[i] = {{i, 1.0}};
    MakeBasis(D, own, n, mesh_edges, g2, &vertices);
  }
  if (graph_levels > 0) {
    FR_ASSIGN_OR_RETURN(auto g, graph_build.get());
    MakeBasis(D, g.binding, g.num_nodes(), g.edges, g2, &graph);
    r.graph_nodes = g.num_nodes();
    // The graph's stiffness at the same alpha penalises a smooth field of maps as much as the
    // vertices' does: for maps varying linearly along the skin an edge's term is (l_e . grad X)^2, so
    // the two energies differ by the ratio of their sums of squared edge lengths.
    double mesh_l2 = 0, graph_l2 = 0;
    for (int e = 0; e < mesh_edges.rows(); ++e) {
      mesh_l2 += (V0.row(mesh_edges(e, 0)) - V0.row(mesh_edges(e, 1))).squaredNorm();
    }
    for (int e = 0; e < g.edges.rows(); ++e) {
      graph_l2 += (V0.row(g.nodes[g.edges(e, 0)]) - V0.row(g.nodes[g.edges(e, 1)])).squaredNorm();
    }
    graph_alpha_scale = graph_l2 > 0 ? mesh_l2 / graph_l2 : 1.0;
  }
  r.seconds_setup = Since(t_setup);

  std::vector<double> lmw(n, 0.0);
  Eigen::MatrixXd V = V0;
  Eigen::MatrixXd targets;
  Eigen::VectorXd dist;
  std::vector<char> acc;
  std::vector<int> closest_triangle;  // per vertex, the last step's: the next step's search starts there
  Eigen::MatrixXd X;  // the last solution of the current basis, #4m by 3 (normalised units): the warm start
  Eigen::MatrixXd G;  // displacement levels: g, where the graph levels left the vertices (#n by 3, normalised)
  for (int level = 0; level < levels; ++level) {
    SolveBasis& b = level < graph_levels ? graph : vertices;
    if (level == graph_levels) X.resize(0, 3);
    const double alpha = o.stiffness[level] * (level < graph_levels ? graph_alpha_scale : 1.0);
    const double f = levels > 1 ? double(level) / (levels - 1) : 1.0;
    const double beta = o.landmark_weight + f * (o.landmark_final - o.landmark_weight);
    std::fill(lmw.begin(), lmw.end(), 0.0);
    for (int l = 0; l < L; ++l) lmw[in.landmark_vertices[l]] += beta * lw[l];
    const double sigma = o.robust_scale_mm > 0 && o.robust_scale_final_mm > 0
                             ? o.robust_scale_mm * std::pow(o.robust_scale_final_mm / o.robust_scale_mm, f)
                             : 0.0;
    for (int step = 0; step < o.max_iterations; ++step) {
      auto t0 = Clock::now();
      Eigen::MatrixXd N = VertexNormals(V, *in.F);
      FindCorrespondences(V, N, *in.scan, o, &targets, &acc, &dist, &closest_triangle);
      r.seconds_closest += Since(t0);
      t0 = Clock::now();
      // Per vertex: the weight c_i of its pull and the pull itself, y_i = sum of weight * target
      // (normalised): data, landmarks and the tangent anchor. A = alpha K + J^T diag(c) J,
      // B = J^T Y. A vertex without a pull keeps a 1e-12 weight so that A's pattern never changes.
      Eigen::VectorXd c(n);
      Eigen::MatrixXd Y = Eigen::MatrixXd::Zero(n, 3);
      for (int i = 0; i < n; ++i) {
        double w = acc[i] ? region[i] : 0.0;
        if (w > 0 && sigma > 0) w *= std::exp(-dist[i] * dist[i] / (2 * sigma * sigma));
        c[i] = w + lmw[i] + o.tangent_anchor + 1e-12;
        if (w > 0) Y.row(i) += w * (targets.row(i) - centroid) / s;
        if (o.tangent_anchor > 0) {
          Eigen::RowVector3d a = V0.row(i);
          if (acc[i]) a += N.row(i) * N.row(i).dot(targets.row(i) - V0.row(i));
          Y.row(i) += o.tangent_anchor * (a - centroid) / s;
        }
      }
      for (int l = 0; l < L; ++l) {
        const int i = in.landmark_vertices[l];
        Y.row(i) += beta * lw[l] * (in.landmark_targets.row(l) - centroid) / s;
      }
      Eigen::MatrixXd Vn;  // the step's new positions (mm)
      if (displacement && level >= graph_levels) {
        if (G.rows() == 0) G = (V.rowwise() - centroid) / s;
        const double alpha_d = o.displacement_stiffness * alpha;
        displacements.Assemble(c, alpha_d);
        const Eigen::MatrixXd B = Y - c.asDiagonal() * G;
        r.seconds_assemble += Since(t0);
        auto t1 = Clock::now();
        if (!displacements.analysed) {
          displacements.solver.analyzePattern(displacements.A);
          displacements.analysed = true;
        }
        displacements.solver.factorize(displacements.A);
        ++r.factorizations;
        if (displacements.solver.info() != Eigen::Success) {
          return MakeError(ErrorCode::kInternal, fmt::format("nicp: factorisation failed at stiffness {}", alpha));
        }
        const Eigen::MatrixXd delta = displacements.solver.solve(B);
        r.seconds_factor += Since(t1);
        Vn = ((G + delta) * s).rowwise() + centroid;
      } else {
        b.Assemble(D, c, alpha);
        const Eigen::SparseMatrix<double>& A = b.A;
        const Eigen::MatrixXd B = b.JT * Y + b.hold_rhs;
        r.seconds_assemble += Since(t0);
        auto t1 = Clock::now();
        // A level's first step factorises; its later steps differ only where a correspondence was
        // accepted or dropped, so the level's factor preconditions conjugate gradients from the last
        // solution, and a new factor is made only when they do not converge within the cap.
        bool solved = false;
        if (step > 0 && o.refactor_iterations > 0) {
          int it = PreconditionedCg(A, b.solver, B, o.solve_tolerance, o.refactor_iterations, &X);
          r.cg_iterations += std::abs(it);
          solved = it > 0;
        }
        r.seconds_cg += Since(t1);
        t1 = Clock::now();
        if (!solved) {
          if (!b.analysed) {
            b.solver.analyzePattern(A);
            b.analysed = true;
          }
          b.solver.factorize(A);
          ++r.factorizations;
          if (b.solver.info() != Eigen::Success) {
            return MakeError(ErrorCode::kInternal, fmt::format("nicp: factorisation failed at stiffness {}", alpha));
          }
          X = b.solver.solve(B);
          r.seconds_factor += Since(t1);
        }
        Vn = ((b.J * X) * s).rowwise() + centroid;
      }
      const double motion = (Vn - V).rowwise().norm().maxCoeff();
      V = std::move(Vn);
      r.seconds_solve += Since(t0);
      ++r.steps;
      if (in.progress) in.progress(level, step, motion);
      if (motion < o.converge_mm) break;
    }
  }
  Eigen::MatrixXd N = VertexNormals(V, *in.F);
  FindCorrespondences(V, N, *in.scan, o, &targets, &acc, &dist, &closest_triangle);
  r.V = V;
  r.residual_mm = dist;
  r.inlier = acc;
  return r;
}

}  // namespace facerig::recon
