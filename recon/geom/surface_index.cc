#include "recon/geom/surface_index.h"

#include <embree3/rtcore.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "recon/geom/topology.h"

namespace facerig::recon {

struct SurfaceIndex::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                  const Eigen::Vector3d& c, Eigen::Vector3d* bary) {
  Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    *bary = {1, 0, 0};
    return a;
  }
  Eigen::Vector3d bp = p - b;
  double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) {
    *bary = {0, 1, 0};
    return b;
  }
  double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    double v = d1 / (d1 - d3);
    *bary = {1 - v, v, 0};
    return a + v * ab;
  }
  Eigen::Vector3d cp = p - c;
  double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) {
    *bary = {0, 0, 1};
    return c;
  }
  double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    double w = d2 / (d2 - d6);
    *bary = {1 - w, 0, w};
    return a + w * ac;
  }
  double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    *bary = {0, 1 - w, w};
    return b + w * (c - b);
  }
  double denom = 1.0 / (va + vb + vc);
  double v = vb * denom, w = vc * denom;
  *bary = {1 - v - w, v, w};
  return a + ab * v + ac * w;
}

SurfaceIndex::SurfaceIndex(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F)
    : impl_(std::make_unique<Impl>()), V_(V), F_(F) {
  N_ = VertexNormals(V, F);
  boundary_ = BoundaryVertices(static_cast<int>(V.rows()), F);
  vn_.resize(V.rows(), 6);
  vn_.leftCols(3) = V;
  vn_.rightCols(3) = N_;
  impl_->device = rtcNewDevice(nullptr);  // BVH builds use Embree's threads; queries run on ours
  if (!impl_->device) throw std::runtime_error("Embree: cannot create a device");
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_MEDIUM);  // SAH binning: builds several times faster than HIGH (spatial splits) for a few % slower queries
  RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vb = static_cast<float*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), V.rows()));
  for (int i = 0; i < V.rows(); ++i) {
    for (int k = 0; k < 3; ++k) vb[3 * i + k] = static_cast<float>(V(i, k));
  }
  auto* ib = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), F.rows()));
  for (int f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k) ib[3 * f + k] = static_cast<unsigned>(F(f, k));
  }
  rtcCommitGeometry(geom);
  rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(impl_->scene);
}

SurfaceIndex::~SurfaceIndex() = default;

SurfacePoint SurfaceIndex::Complete(int tri, const Eigen::Vector3d& bary, double distance) const {
  SurfacePoint s;
  s.found = true;
  s.triangle = tri;
  s.bary = bary;
  s.distance = distance;
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) {
    const int v = F_(tri, k);
    const double* x = vn_.data() + 6 * static_cast<size_t>(v);  // position, normal: one cache line
    for (int c = 0; c < 3; ++c) {
      s.point[c] += bary[k] * x[c];
      n[c] += bary[k] * x[3 + c];
    }
    s.on_boundary = s.on_boundary || boundary_[v];
  }
  double l = n.norm();
  s.normal = l > 0 ? Eigen::Vector3d(n / l) : Eigen::Vector3d::Zero();
  return s;
}

namespace {
struct ClosestState {
  const Eigen::MatrixXd* V;
  const Eigen::MatrixXi* F;
  Eigen::Vector3d q;
  double best2 = std::numeric_limits<double>::infinity();
  int tri = -1;
  Eigen::Vector3d bary = Eigen::Vector3d::Zero();
};

bool ClosestCallback(RTCPointQueryFunctionArguments* args) {
  auto* st = static_cast<ClosestState*>(args->userPtr);
  const int f = static_cast<int>(args->primID);
  const auto& V = *st->V;
  const auto& F = *st->F;
  Eigen::Vector3d bary;
  Eigen::Vector3d p = ClosestOnTriangle(st->q, V.row(F(f, 0)), V.row(F(f, 1)), V.row(F(f, 2)), &bary);
  double d2 = (p - st->q).squaredNorm();
  if (d2 < st->best2) {
    st->best2 = d2;
    st->tri = f;
    st->bary = bary;
    args->query->radius = static_cast<float>(std::sqrt(d2));
    return true;  // the radius shrank
  }
  return false;
}
}  // namespace

SurfacePoint SurfaceIndex::Closest(const Eigen::Vector3d& q, double max_distance) const {
  return Closest(q, max_distance, -1);
}

SurfacePoint SurfaceIndex::Closest(const Eigen::Vector3d& q, double max_distance, int hint) const {
  RTCPointQuery query;
  query.x = static_cast<float>(q.x());
  query.y = static_cast<float>(q.y());
  query.z = static_cast<float>(q.z());
  query.time = 0;
  query.radius = static_cast<float>(max_distance);
  RTCPointQueryContext ctx;
  rtcInitPointQueryContext(&ctx);
  ClosestState st{&V_, &F_, q};
  if (hint >= 0 && hint < F_.rows()) {
    Eigen::Vector3d bary;
    const Eigen::Vector3d p =
        ClosestOnTriangle(q, V_.row(F_(hint, 0)), V_.row(F_(hint, 1)), V_.row(F_(hint, 2)), &bary);
    const double d = (p - q).norm();
    if (d <= max_distance) {
      st.best2 = d * d;
      st.tri = hint;
      st.bary = bary;
      // Embree's radius is single precision: a little over d, so that a triangle closer than the
      // hint's by less than float rounding is still visited (the callback compares in double).
      query.radius = static_cast<float>(std::min(max_distance, d * (1 + 1e-6) + 1e-6));
    }
  }
  rtcPointQuery(impl_->scene, &query, &ctx, ClosestCallback, &st);
  if (st.tri < 0 || std::sqrt(st.best2) > max_distance) return {};
  return Complete(st.tri, st.bary, std::sqrt(st.best2));
}

SurfacePoint SurfaceIndex::Ray(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  rh.ray.org_x = static_cast<float>(o.x());
  rh.ray.org_y = static_cast<float>(o.y());
  rh.ray.org_z = static_cast<float>(o.z());
  rh.ray.dir_x = static_cast<float>(d.x());
  rh.ray.dir_y = static_cast<float>(d.y());
  rh.ray.dir_z = static_cast<float>(d.z());
  rh.ray.tnear = static_cast<float>(t_min);
  rh.ray.tfar = static_cast<float>(t_max);
  rh.ray.time = 0;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &ctx, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return {};
  // Embree's (u, v) weight corners 1 and 2.
  Eigen::Vector3d bary(1.0 - rh.hit.u - rh.hit.v, rh.hit.u, rh.hit.v);
  return Complete(static_cast<int>(rh.hit.primID), bary, rh.ray.tfar);
}

void SurfaceIndex::Rays(const std::vector<Eigen::Vector3d>& o, const std::vector<Eigen::Vector3d>& d, double t_min,
                        double t_max, std::vector<SurfacePoint>* out) const {
  const size_t n = std::min(o.size(), d.size());
  out->assign(n, SurfacePoint{});
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  for (size_t b = 0; b < n; b += 16) {
    alignas(64) int valid[16];
    alignas(64) RTCRayHit16 rh;
    for (int k = 0; k < 16; ++k) {
      const size_t i = b + k;
      valid[k] = i < n ? -1 : 0;
      const size_t j = i < n ? i : b;  // padding lanes repeat a real ray (masked off)
      rh.ray.org_x[k] = static_cast<float>(o[j].x());
      rh.ray.org_y[k] = static_cast<float>(o[j].y());
      rh.ray.org_z[k] = static_cast<float>(o[j].z());
      rh.ray.dir_x[k] = static_cast<float>(d[j].x());
      rh.ray.dir_y[k] = static_cast<float>(d[j].y());
      rh.ray.dir_z[k] = static_cast<float>(d[j].z());
      rh.ray.tnear[k] = static_cast<float>(t_min);
      rh.ray.tfar[k] = static_cast<float>(t_max);
      rh.ray.time[k] = 0;
      rh.ray.mask[k] = 0xFFFFFFFFu;
      rh.ray.id[k] = 0;
      rh.ray.flags[k] = 0;
      rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
    }
    rtcIntersect16(valid, impl_->scene, &ctx, &rh);
    for (int k = 0; k < 16 && b + k < n; ++k) {
      if (rh.hit.geomID[k] == RTC_INVALID_GEOMETRY_ID) continue;
      Eigen::Vector3d bary(1.0 - rh.hit.u[k] - rh.hit.v[k], rh.hit.u[k], rh.hit.v[k]);
      (*out)[b + k] = Complete(static_cast<int>(rh.hit.primID[k]), bary, rh.ray.tfar[k]);
    }
  }
}

SurfacePoint SurfaceIndex::RayBothWays(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double bound) const {
  SurfacePoint plus = Ray(o, d, 0, bound);
  SurfacePoint minus = Ray(o, -d, 0, plus.found ? plus.distance : bound);
  if (minus.found && (!plus.found || minus.distance < plus.distance)) {
    minus.distance = -minus.distance;
    return minus;
  }
  return plus;
}

}  // namespace facerig::recon
