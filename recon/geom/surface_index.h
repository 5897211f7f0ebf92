// Closest-point and ray queries against a triangle mesh, on Embree 3 (BVH built once, queries are
// thread-safe). Positions are single precision inside Embree; results are returned in double.
// Units are the mesh's (mm in recon).
#pragma once

#include <Eigen/Core>

#include <memory>
#include <vector>

namespace facerig::recon {

struct SurfacePoint {
  bool found = false;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   // on the surface
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // unit; interpolated vertex normal (smooth)
  int triangle = -1;
  Eigen::Vector3d bary = Eigen::Vector3d::Zero();    // weights of the triangle's corners 0, 1, 2
  double distance = 0;                               // |query - point|, or the ray parameter t
  bool on_boundary = false;                          // the triangle touches a mesh boundary vertex
};

class SurfaceIndex {
 public:
  // Builds the BVH over (V #V by 3, F #F by 3). Vertex normals are computed for interpolation.
  SurfaceIndex(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);
  ~SurfaceIndex();
  SurfaceIndex(const SurfaceIndex&) = delete;
  SurfaceIndex& operator=(const SurfaceIndex&) = delete;

  // The closest surface point within `max_distance` (found = false if none).
  SurfacePoint Closest(const Eigen::Vector3d& q, double max_distance) const;
  // The same point, found faster when `hint` (a triangle index, or -1 for none) is near q's closest
  // triangle, e.g. the last answer for a point that moved a little (ICP): the hint is tested first, so
  // the search starts at its distance instead of max_distance. Where two triangles are equally close
  // (a shared edge or corner) the hint is kept; otherwise the answer does not depend on the hint.
  SurfacePoint Closest(const Eigen::Vector3d& q, double max_distance, int hint) const;
  // The first hit of origin + t * dir (dir need not be unit; t is in units of |dir|) for t in
  // [t_min, t_max]. Back faces count as hits.
  SurfacePoint Ray(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min, double t_max) const;
  // Ray(origins[i], dirs[i], t_min, t_max) for all i, traced in coherent packets of 16 (Embree's
  // rtcIntersect16; 8-wide was ~15 % slower): neighbouring rays (a row of texels) share traversal. `out` is resized.
  void Rays(const std::vector<Eigen::Vector3d>& origins, const std::vector<Eigen::Vector3d>& dirs, double t_min,
            double t_max, std::vector<SurfacePoint>* out) const;
  // The hit with the smallest |t| of the two rays origin +- s * dir, s in [0, bound]; distance is the
  // signed t (negative on the -dir side).
  SurfacePoint RayBothWays(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double bound) const;

  const Eigen::MatrixXd& V() const { return V_; }
  const Eigen::MatrixXi& F() const { return F_; }
  const Eigen::MatrixXd& vertex_normals() const { return N_; }

 private:
  SurfacePoint Complete(int tri, const Eigen::Vector3d& bary, double distance) const;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  Eigen::MatrixXd V_;
  Eigen::MatrixXi F_;
  Eigen::MatrixXd N_;
  Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> vn_;  // V_ and N_ interleaved, for hits
  std::vector<char> boundary_;
};

// Closest point on triangle (a, b, c) to p; `bary` receives its barycentric weights (Ericson,
// Real-Time Collision Detection 5.1.5).
Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                  const Eigen::Vector3d& c, Eigen::Vector3d* bary);

}  // namespace facerig::recon
