// Optimal-step non-rigid ICP (Amberg, Romdhani, Vetter, CVPR 2007) of a template onto a scan.
//
// Amberg's unknowns: one affine map per template vertex, X = [X_1; ...; X_n], #4n by 3, acting on the
// homogeneous vertex: v_i' = [v_i^T 1] X_i. Template coordinates are normalised internally,
// v = (V - centroid) / length_scale_mm, so that gamma compares rotation/skew with translation as in
// the paper. For a stiffness alpha and landmark weight beta the step minimises
//   E(X) = sum_i w_i |[v_i 1] X_i - u_i|^2                     (data: u_i = closest scan point)
//        + alpha sum_(i,j) in edges |G (X_i - X_j)|_F^2,  G = diag(1, 1, 1, gamma)   (stiffness)
//        + beta sum_l |[v_l 1] X_l - p_l|^2                     (landmarks, p_l = scan landmark)
//        + kappa sum_i |[v_i 1] X_i - a_i|^2,  a_i = x0_i + n_i n_i^T (u_i - x0_i)   (tangent anchor)
// where x0_i is the start and n_i the current normal: a_i is the start slid along its normal onto the
// plane of its correspondence, so the anchor lets the surface move onto the scan but resists sliding
// along it (which the data cannot see on smooth skin); a_i = x0_i without a correspondence.
// Coarse to fine (NicpOptions::graph_levels): the first, stiff levels solve one affine map per node of
// a deformation graph (deformation_graph.h) instead of one per vertex, X = [X_1; ...; X_m], #4m by 3,
// and vertex i moves by the blend sum_k phi_ik [v_i 1] X_k of its nodes' maps; the stiffness then
// runs over the graph's edges. The later levels are per vertex: by default (NicpOptions::vertex_level
// = kDisplacement) one displacement per vertex on top of where the graph levels left it, g (#n by 3,
// normalised; the start when there are no graph levels):
//   x_i = g_i + delta_i,
//   E(delta) = sum_i w_i |x_i - u_i|^2 + alpha' sum_(i,j) in edges |delta_i - delta_j|^2
//            + beta sum_l |x_l - p_l|^2 + kappa sum_i |x_i - a_i|^2,   alpha' = displacement_stiffness alpha,
// i.e. (diag(c) + alpha' L) delta = Y - diag(c) g with L the mesh's graph Laplacian (#n by #n, three
// right-hand sides): 4 times fewer unknowns and 16 times fewer non-zeros than the affine maps, so each
// step factorises. The graph's maps carry the smooth deformation (rotations and stretches, which a
// membrane on the displacements would resist); the displacements add the skin's own shape, and resist
// sliding along it, relative to the coarse fit. vertex_level = kAffine keeps Amberg's per-vertex maps above.
// On the graph (and affine) levels the step is a sparse 4m by 4m normal system A X = B (m units: nodes or vertices)
// with three right-hand sides, A = J^T diag(c) J + alpha K with J (#n by 4m) the blend, c the per-vertex weights and K
// the stiffness. Its pattern does not change, so the fill-reducing order is computed once per basis on the #m by #m
// graph of units (METIS nested dissection), the system is built in that order, and each step writes its values in place
// (alpha K and the hold precomputed, each vertex's c_i (phi phi^T) (x) (d d^T) blocks added at precomputed offsets).
// Within one alpha the matrix changes only through the data weights (a correspondence accepted or dropped, its robust
// weight as it moves), so the numeric Cholesky
// (CHOLMOD supernodal LL^T) is done at the level's first step and the later steps solve by conjugate gradients
// preconditioned with it, from the last solution (to NicpOptions::solve_tolerance; a new factor only when they do not
// converge). alpha runs through a decreasing schedule; at each alpha the step repeats until no vertex moves more than
// converge_mm. beta fades linearly from landmark_weight at the first alpha to landmark_final at the last.
// Correspondences are dropped (w_i = 0) when farther than max_distance_mm, when the normals differ by more than
// max_normal_angle_deg, or when the scan point lies on a triangle touching the scan's boundary (holes, cropped edges);
// w_i is otherwise the vertex's region weight times a Welsch weight exp(-d_i^2 / (2 sigma^2)) of its distance d_i,
// sigma annealed from NicpOptions::robust_scale_mm at the first alpha to robust_scale_final_mm at the last.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/geom/surface_index.h"
#include "recon/register/deformation_graph.h"

namespace facerig::recon {

// What the per-vertex levels (those after NicpOptions::graph_levels) solve for; see above.
enum class VertexLevel {
  kDisplacement,  // one displacement per vertex over the graph levels' fit, membrane stiffness
  kAffine,        // one affine map per vertex (Amberg), the stiffness on the maps' differences
};
const char* VertexLevelName(VertexLevel v);

struct NicpOptions {
  std::vector<double> stiffness = {100, 50, 20, 10, 5, 2, 1};  // alpha schedule, decreasing
  double gamma = 1.0;                   // weight of translation against the linear part in G
  double length_scale_mm = 100.0;       // coordinate normalisation (about a face's size)
  double landmark_weight = 10.0;        // beta at the first alpha
  double landmark_final = 0.5;          // beta at the last alpha
  double tangent_anchor = 0;            // kappa (data weights are <= 1); 0 = Amberg's energy. Only for a
                                        // start already right along the skin (an expression's model
                                        // fit): from a template far off it holds the error in place
  int max_iterations = 6;               // steps per alpha at most
  double converge_mm = 0.02;            // a level ends when no vertex moves more than this
  // Robust data weights (Welsch): an accepted correspondence at distance d pulls with w_i exp(-d^2 / (2 sigma^2)),
  // sigma going geometrically from robust_scale_mm at the first level to robust_scale_final_mm at the last
  // (mm; both 0 = off, hard rejection only). A vertex over a hole in the scan (nostrils, the mouth, the
  // eyelids' seam), dragged by its neighbours, meets a surface across the gap only when the fit is
  // already close elsewhere: late levels then trust a far point little instead of snapping onto it.
  // Defaults: half max_distance_mm at the first level, 1 mm (the order of the template's edge length
  // on the face) at the last.
  double robust_scale_mm = 4.0;
  double robust_scale_final_mm = 1.0;
  double max_distance_mm = 8.0;         // correspondence rejection: distance
  double max_normal_angle_deg = 60.0;   // correspondence rejection: normal angle
  bool reject_boundary = true;          // correspondence rejection: scan boundary
  // Coarse to fine: the first graph_levels stiffness levels solve one affine map per node of a
  // deformation graph (deformation_graph.h) instead of one per vertex; a vertex moves by the blend of
  // its nodes' maps. The stiffness then sums over the graph's edges, alpha scaled by
  // sum_(mesh edges) l^2 / sum_(graph edges) l^2 (template lengths), so that a smooth field of maps
  // costs the same at the same alpha (about 0.32 on the template at 10 mm). 0 = every level per vertex
  // (Amberg). The defaults put all levels but the last (100 .. 2) on a 10 mm graph (about 1,300 nodes
  // on the 11k-vertex template) and keep the last per vertex, where landmarks are held at their
  // vertices and the skin's own shape is fitted.
  int graph_levels = 6;
  DeformationGraphOptions graph;
  VertexLevel vertex_level = VertexLevel::kDisplacement;
  double displacement_stiffness = 1.0;  // kDisplacement: alpha' / alpha (dimensionless, > 0)
  // The linear solves of the graph and affine levels: a level's first step factorises the normal system; a later step
  // of the level runs conjugate gradients preconditioned by that factor, warm-started from the last solution, to a
  // residual below solve_tolerance times the right-hand side's (dimensionless, per coordinate), and
  // refactorises only when they need more than refactor_iterations (0 = factorise every step).
  int refactor_iterations = 8;
  double solve_tolerance = 1e-7;
  int threads = 0;                      // closest-point queries; 0 = all cores
  Status Check() const;
};

struct NicpResult {
  Eigen::MatrixXd V;                 // #n by 3, mm: the deformed template
  Eigen::VectorXd residual_mm;       // #n, distance to the closest scan point at the end (-1 if none)
  std::vector<char> inlier;          // #n, the correspondence was accepted in the last step
  int steps = 0;                     // linear solves done
  int factorizations = 0;            // numeric Cholesky factorisations among them
  int cg_iterations = 0;             // preconditioned CG iterations (each one a solve with the factor)
  int graph_nodes = 0;               // nodes of the deformation graph (0: not used)
  VertexLevel vertex_level = VertexLevel::kDisplacement;  // what the per-vertex levels solved for
  double seconds_setup = 0;          // building the graph and the systems' constant parts
  double seconds_closest = 0, seconds_solve = 0;  // where the time went
  // seconds_solve's parts: building the normal systems, CG iterations, factorisations (with their solve)
  double seconds_assemble = 0, seconds_cg = 0, seconds_factor = 0;
};

struct NicpInput {
  const Eigen::MatrixXd* V = nullptr;       // template, #n by 3 mm, already aligned to the scan
  const Eigen::MatrixXi* F = nullptr;       // template triangles
  const SurfaceIndex* scan = nullptr;
  Eigen::VectorXd vertex_weight;            // #n region weights in [0, 1] (empty = 1)
  std::vector<int> landmark_vertices;       // template vertex ids
  Eigen::MatrixXd landmark_targets;         // #L by 3 mm on the scan
  Eigen::VectorXd landmark_weights;         // #L in [0, 1] (empty = 1)
  // Called after each solve with (level, step, max vertex motion mm).
  std::function<void(int, int, double)> progress;
};

Result<NicpResult> NonRigidIcp(const NicpInput& in, const NicpOptions& options);

// Closest-point correspondences for `V` (#n by 3) with the rejection rules above; `normals` are the
// template's vertex normals. Returns the targets (#n by 3), and per vertex the accepted flag and distance.
// `triangles` (optional): on entry, per vertex a scan triangle to try first (SurfaceIndex::Closest's
// hint: the last call's answer when the vertices moved a little; -1 or an empty vector for none); on
// return, each vertex's closest triangle (-1 when none is within max_distance_mm).
void FindCorrespondences(const Eigen::MatrixXd& V, const Eigen::MatrixXd& normals, const SurfaceIndex& scan,
                         const NicpOptions& options, Eigen::MatrixXd* targets, std::vector<char>* accepted,
                         Eigen::VectorXd* distance_mm, std::vector<int>* triangles = nullptr);

}  // namespace facerig::recon
