#include "recon/mvs/patch_match.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "common/base/parallel.h"
#include "recon/mvs/ncc_kernel.h"

namespace facerig::recon {
namespace {

constexpr float kMaxCost = 2.0f;
constexpr int kMaxSources = 16;
constexpr int kMaxSamples = 448;  // (2 * 10 + 1)^2 = 441, padded to a multiple of 8 (ncc_kernel.h)

uint64_t Mix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

struct Rng {
  uint64_t s;
  float Uniform() {  // [0, 1)
    s = Mix(s);
    return float(s >> 40) * (1.0f / 16777216.0f);
  }
};

using Mat3f = Eigen::Matrix3f;
using Vec3f = Eigen::Vector3f;

using Image = NccImage;

Image Wrap(const cv::Mat& m) {
  Image im;
  im.w = m.cols;
  im.h = m.rows;
  im.p = m.ptr<float>(0);
  im.stride = int(m.step1());
  return im;
}

struct Source {
  Image image;
  // The homography of the plane n . Y = n . X (reference frame) is
  //   H = K_s (R + t n^T / (n . X)) K_r^-1 = A + b m^T,  A = K_s R K_r^-1, b = K_s t, m = K_r^-T n / (n . X),
  // so a hypothesis costs one outer product per source.
  Mat3f A;
  Vec3f b;
  Vec3f centre_in_ref;  // the source camera's centre in the reference frame
};

struct Hypothesis {
  float depth;
  Vec3f normal;
};

// Everything one reference view's search needs at one pyramid level.
class Searcher {
 public:
  Searcher(const Image& ref, const cv::Mat& mask, const RigCamera& cam, std::vector<Source> sources, double dmin,
           double dmax, const PatchMatchOptions& o, uint64_t seed)
      : ref_(ref),
        mask_(mask),
        sources_(std::move(sources)),
        dmin_(float(dmin)),
        dmax_(float(dmax)),
        o_(o),
        seed_(seed) {
    K_ << float(cam.fx), 0, float(cam.cx), 0, float(cam.fy), float(cam.cy), 0, 0, 1;
    Kinv_ = K_.inverse();
    const int r = o.window_radius, step = o.window_step;
    float ss = float(o.sigma_spatial > 0 ? o.sigma_spatial : o.window_radius);
    inv2ss_ = 1.0f / (2.0f * ss * ss);
    inv2sc_ = float(1.0 / (2.0 * o.sigma_color * o.sigma_color));
    for (int dy = -r; dy <= r; dy += step)
      for (int dx = -r; dx <= r; dx += step) {
        off_x_[num_offsets_] = float(dx);
        off_y_[num_offsets_] = float(dy);
        ++num_offsets_;
      }
    corner_lo_ = float(-r);
    corner_hi_ = float(-r + (r * 2 / step) * step);
    depth_.assign(size_t(ref.w) * ref.h, 0.0f);
    normal_.assign(size_t(ref.w) * ref.h, Vec3f(0, 0, -1));
    cost_.assign(size_t(ref.w) * ref.h, kMaxCost);
  }

  bool Wanted(int row, int col) const { return mask_.empty() || mask_.at<uint8_t>(row, col) != 0; }

  Vec3f Ray(float x, float y) const { return Kinv_ * Vec3f(x, y, 1.0f); }

  Rng RngAt(int sweep, int row, int col) const {
    return Rng{Mix(seed_ ^ Mix(uint64_t(sweep) * 0x10001ULL + uint64_t(row) * 0x9E3779B1ULL + uint64_t(col)))};
  }

  Vec3f RandomNormal(Rng& rng, const Vec3f& ray) const {
    // Uniform on the cap of 60 deg around -ray.
    Vec3f axis = -ray.normalized();
    float cos_max = 0.5f;
    float z = 1.0f - rng.Uniform() * (1.0f - cos_max);
    float phi = 6.2831853f * rng.Uniform();
    float s = std::sqrt(std::max(0.0f, 1.0f - z * z));
    Vec3f a = std::abs(axis.x()) < 0.9f ? Vec3f(1, 0, 0) : Vec3f(0, 1, 0);
    Vec3f u = axis.cross(a).normalized();
    Vec3f v = axis.cross(u);
    return (z * axis + s * std::cos(phi) * u + s * std::sin(phi) * v).normalized();
  }

  // The reference window at (row, col): values and bilateral weights, and the weighted mean and variance.
  struct Window {
    std::array<float, kMaxSamples> v, w;
    int n = 0;
    float sw = 0;  // sum of the weights
    float mean = 0, var = 0;
  };

  void FillWindow(int row, int col, Window* win) const {
    auto at = [&](int r, int c) { return ref_.p[size_t(r) * size_t(ref_.stride) + size_t(c)]; };
    float c = at(row, col);
    win->n = 0;
    float sw = 0, swv = 0, swvv = 0;
    for (int i = 0; i < num_offsets_; ++i) {
      const float ox = off_x_[i], oy = off_y_[i];
      int rr = row + int(oy), cc = col + int(ox);
      float val = (rr >= 0 && cc >= 0 && rr < ref_.h && cc < ref_.w) ? at(rr, cc) : c;
      float d = val - c;
      float wt = std::exp(-d * d * inv2sc_ - (ox * ox + oy * oy) * inv2ss_);
      win->v[win->n] = val;
      win->w[win->n] = wt;
      ++win->n;
      sw += wt;
      swv += wt * val;
      swvv += wt * val * val;
    }
    // Zero weights up to a multiple of 8 (the AVX2 kernel's lanes).
    for (int i = win->n; i < ((win->n + 7) & ~7); ++i) win->v[i] = win->w[i] = 0.0f;
    win->sw = sw;
    win->mean = swv / sw;
    win->var = std::max(swvv / sw - win->mean * win->mean, 0.0f);
  }

  float Cost(int row, int col, const Window& win, const Hypothesis& h) const {
    float x = float(col) + 0.5f, y = float(row) + 0.5f;
    Vec3f X = h.depth * Ray(x, y);
    float nx = h.normal.dot(X);
    if (!(nx < -1e-6f) || h.depth <= 0.0f) return kMaxCost;
    if (win.var < 1e-8f) return kMaxCost;  // a flat window matches anything
    const Vec3f m = Kinv_.transpose() * h.normal / nx;
    NccWindow nwin{off_x_.data(), off_y_.data(), win.w.data(), win.v.data(), win.n};
    std::array<float, kMaxSources> costs;
    int ns = int(sources_.size());
    for (int s = 0; s < ns; ++s) {
      const Source& src = sources_[s];
      costs[s] = kMaxCost;
      // The plane must face the source too, at under 80 deg.
      Vec3f to_src = (src.centre_in_ref - X).normalized();
      if (h.normal.dot(to_src) < 0.17f) continue;
      const Mat3f H = src.A + src.b * m.transpose();
      // The window's image is the homography of a square: when the projective depth is positive at its
      // four corners it is positive inside (it is affine in q), and the image of the square is the convex
      // hull of the corners' images, so four corners inside the image mean every sample is.
      const Vec3f hp = H * Vec3f(x, y, 1.0f);
      bool inside = true;
      for (float cy : {corner_lo_, corner_hi_})
        for (float cx : {corner_lo_, corner_hi_}) {
          Vec3f hc = hp + cx * H.col(0) + cy * H.col(1);
          if (!(hc.z() > 1e-6f)) {
            inside = false;
            continue;
          }
          float u = hc.x() / hc.z() - 0.5f, v = hc.y() / hc.z() - 0.5f;
          inside = inside && u >= 0.0f && v >= 0.0f && u < float(src.image.w - 1) && v < float(src.image.h - 1);
        }
      if (!inside) continue;
      const Eigen::Matrix<float, 3, 3, Eigen::RowMajor> Hr = H;
      const NccMomentSums mom = kernel_(src.image, Hr.data(), x, y, nwin);
      const float sw = win.sw, su = mom.su, suu = mom.suu, suv = mom.suv;
      float mu = su / sw;
      float var_u = suu / sw - mu * mu;
      float cov = suv / sw - mu * win.mean;
      if (var_u < 1e-8f) continue;
      float ncc = cov / std::sqrt(var_u * win.var);
      costs[s] = 1.0f - std::clamp(ncc, -1.0f, 1.0f);
    }
    int k = std::min(o_.top_k, ns);
    std::partial_sort(costs.begin(), costs.begin() + k, costs.begin() + ns);
    float sum = 0;
    for (int i = 0; i < k; ++i) sum += costs[i];
    return sum / float(k);
  }

  void RandomInit(int level_sweep) {
    ParallelFor(
        ref_.h,
        [&](int row) {
          Window win;
          for (int col = 0; col < ref_.w; ++col) {
            size_t i = size_t(row) * ref_.w + col;
            if (!Wanted(row, col)) continue;
            Rng rng = RngAt(level_sweep, row, col);
            Hypothesis h{dmin_ + rng.Uniform() * (dmax_ - dmin_), RandomNormal(rng, Ray(col + 0.5f, row + 0.5f))};
            FillWindow(row, col, &win);
            depth_[i] = h.depth;
            normal_[i] = h.normal;
            cost_[i] = Cost(row, col, win, h);
          }
        },
        o_.threads);
  }

  // Initialises from a coarser estimate (half the size) by nearest lookup; costs are re-evaluated.
  void InitFrom(const Searcher& coarse, int level_sweep) {
    ParallelFor(
        ref_.h,
        [&](int row) {
          Window win;
          for (int col = 0; col < ref_.w; ++col) {
            if (!Wanted(row, col)) continue;
            int cr = std::min(row / 2, coarse.ref_.h - 1), cc = std::min(col / 2, coarse.ref_.w - 1);
            size_t ci = size_t(cr) * coarse.ref_.w + cc;
            size_t i = size_t(row) * ref_.w + col;
            Hypothesis h{coarse.depth_[ci], coarse.normal_[ci]};
            if (h.depth <= 0.0f) {
              Rng rng = RngAt(level_sweep, row, col);
              h = {dmin_ + rng.Uniform() * (dmax_ - dmin_), RandomNormal(rng, Ray(col + 0.5f, row + 0.5f))};
            }
            FillWindow(row, col, &win);
            depth_[i] = h.depth;
            normal_[i] = h.normal;
            cost_[i] = Cost(row, col, win, h);
          }
        },
        o_.threads);
  }

  void Sweep(int sweep_id, int colour, float perturb) {
    static const int kNeighbours[8][2] = {{-1, 0}, {1, 0}, {0, -1}, {0, 1}, {-5, 0}, {5, 0}, {0, -5}, {0, 5}};
    ParallelFor(
        ref_.h,
        [&](int row) {
          Window win;
          for (int col = (row + colour) & 1; col < ref_.w; col += 2) {
            if (!Wanted(row, col)) continue;
            size_t i = size_t(row) * ref_.w + col;
            FillWindow(row, col, &win);
            Hypothesis best{depth_[i], normal_[i]};
            float best_cost = cost_[i];
            // Neighbours often carry the same plane (propagation copies it): a plane already costed
            // at this pixel (same normal, depth within 1e-5) is not costed again.
            std::array<Hypothesis, 12> tried;
            int n_tried = 0;
            tried[n_tried++] = best;
            auto Try = [&](const Hypothesis& h) {
              for (int t = 0; t < n_tried; ++t)
                if (tried[t].normal == h.normal && std::abs(tried[t].depth - h.depth) <= 1e-5f * h.depth) return;
              if (n_tried < int(tried.size())) tried[n_tried++] = h;
              float c = Cost(row, col, win, h);
              if (c < best_cost) {
                best_cost = c;
                best = h;
              }
            };
            Vec3f ray = Ray(col + 0.5f, row + 0.5f);
            for (const auto& nb : kNeighbours) {
              int rr = row + nb[0], cc = col + nb[1];
              if (rr < 0 || cc < 0 || rr >= ref_.h || cc >= ref_.w) continue;
              size_t j = size_t(rr) * ref_.w + cc;
              if (depth_[j] <= 0.0f) continue;
              // The neighbour's plane, intersected with this pixel's ray.
              Vec3f Xn = depth_[j] * Ray(cc + 0.5f, rr + 0.5f);
              float denom = normal_[j].dot(ray);
              if (std::abs(denom) < 1e-6f) continue;
              float d = normal_[j].dot(Xn) / denom;
              if (d < dmin_ || d > dmax_) continue;
              Try({d, normal_[j]});
            }
            Rng rng = RngAt(sweep_id, row, col);
            Try({dmin_ + rng.Uniform() * (dmax_ - dmin_), RandomNormal(rng, ray)});
            float dd = (dmax_ - dmin_) * perturb;
            float d = std::clamp(best.depth + (2.0f * rng.Uniform() - 1.0f) * dd, dmin_, dmax_);
            Try({d, best.normal});
            Vec3f n =
                (best.normal + perturb * 2.0f * Vec3f(rng.Uniform() - 0.5f, rng.Uniform() - 0.5f, rng.Uniform() - 0.5f))
                    .normalized();
            if (n.dot(ray) < 0.0f) Try({best.depth, n});
            depth_[i] = best.depth;
            normal_[i] = best.normal;
            cost_[i] = best_cost;
          }
        },
        o_.threads);
  }

  void Run(int iterations, int level, float perturb0) {
    float perturb = perturb0;
    for (int it = 0; it < iterations; ++it) {
      for (int colour = 0; colour < 2; ++colour) Sweep(1000 * level + 2 * it + colour + 1, colour, perturb);
      perturb *= 0.5f;
    }
  }

  DepthEstimate Estimate() const {
    DepthEstimate e;
    e.depth = FloatMap(ref_.w, ref_.h, 1);
    e.normal = FloatMap(ref_.w, ref_.h, 3);
    e.cost = FloatMap(ref_.w, ref_.h, 1, kMaxCost);
    for (int row = 0; row < ref_.h; ++row)
      for (int col = 0; col < ref_.w; ++col) {
        size_t i = size_t(row) * ref_.w + col;
        if (depth_[i] <= 0.0f) continue;
        e.depth.at(row, col) = depth_[i];
        for (int c = 0; c < 3; ++c) e.normal.at(row, col, c) = normal_[i][c];
        e.cost.at(row, col) = cost_[i];
      }
    return e;
  }

  Image ref_;
  cv::Mat mask_;
  std::vector<Source> sources_;
  float dmin_, dmax_;
  const PatchMatchOptions& o_;
  uint64_t seed_;
  Mat3f K_, Kinv_;
  float inv2ss_, inv2sc_;
  // The window's sample offsets, px (zero past num_offsets_: the AVX2 kernel's padding).
  std::array<float, kMaxSamples> off_x_{}, off_y_{};
  int num_offsets_ = 0;
  float corner_lo_ = 0, corner_hi_ = 0;               // the window's extreme offsets, px
  NccKernel kernel_ = NccMoments();
  std::vector<float> depth_;
  std::vector<Vec3f> normal_;
  std::vector<float> cost_;
};

Mat3f Kf(const RigCamera& c) {
  Mat3f K;
  K << float(c.fx), 0, float(c.cx), 0, float(c.fy), float(c.cy), 0, 0, 1;
  return K;
}

}  // namespace

Status PatchMatchOptions::Check() const {
  auto bad = [](const std::string& what) { return MakeError(ErrorCode::kInvalidArgument, "patch match: " + what); };
  if (window_radius < 1 || window_radius > 10) return bad("window_radius must be in [1, 10] px");
  if (window_step < 1 || window_step > window_radius) return bad("window_step must be in [1, window_radius]");
  if (!(sigma_color > 0)) return bad("sigma_color must be > 0");
  if (iterations < 1 || fine_iterations < 0) return bad("iterations must be >= 1 and fine_iterations >= 0");
  if (levels < 1 || levels > 5) return bad("levels must be in [1, 5]");
  if (num_sources < 1 || num_sources > kMaxSources)
    return bad(fmt::format("num_sources must be in [1, {}]", kMaxSources));
  if (top_k < 1 || top_k > num_sources) return bad("top_k must be in [1, num_sources]");
  if (!(min_angle_deg >= 0 && max_angle_deg > min_angle_deg && max_angle_deg < 180))
    return bad("need 0 <= min_angle_deg < max_angle_deg < 180");
  if (!(scene_radius_mm > 0)) return bad("scene_radius_mm must be > 0");
  if (!(max_cost > 0 && max_cost <= 2)) return bad("max_cost must be in (0, 2]");
  if (!(geom_max_reproj_px > 0) || !(geom_max_rel_depth > 0) || geom_min_views < 0)
    return bad("geometric thresholds must be > 0 (geom_min_views >= 0)");
  return OkStatus();
}

Eigen::Vector3d PixelPoint(const RigCamera& c, int row, int col, double depth) {
  Eigen::Vector3d xc((col + 0.5 - c.cx) / c.fx * depth, (row + 0.5 - c.cy) / c.fy * depth, depth);
  return c.R.transpose() * (xc - c.t);
}

Eigen::Vector3d ConvergencePoint(const std::vector<RigCamera>& cams) {
  // Minimises sum_i |(I - a_i a_i^T)(x - c_i)|^2 over the optical axes (c_i, a_i).
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto& c : cams) {
    Eigen::Vector3d a = c.R.transpose() * Eigen::Vector3d(0, 0, 1);
    Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - a * a.transpose();
    A += P;
    b += P * c.Center();
  }
  return A.ldlt().solve(b);
}

std::vector<int> SelectSources(const std::vector<RigCamera>& cams, int ref, const Eigen::Vector3d& centre,
                               const PatchMatchOptions& o) {
  Eigen::Vector3d dr = (cams[ref].Center() - centre).normalized();
  std::vector<std::pair<double, int>> cand;
  for (int i = 0; i < int(cams.size()); ++i) {
    if (i == ref) continue;
    Eigen::Vector3d di = (cams[i].Center() - centre).normalized();
    double angle = std::acos(std::clamp(dr.dot(di), -1.0, 1.0)) * 180.0 / M_PI;
    if (angle >= o.min_angle_deg && angle <= o.max_angle_deg) cand.push_back({angle, i});
  }
  std::sort(cand.begin(), cand.end());
  std::vector<int> out;
  for (const auto& [a, i] : cand) {
    if (int(out.size()) == o.num_sources) break;
    out.push_back(i);
  }
  return out;
}

DepthEstimate EstimateDepth(const std::vector<MvsView>& views, int ref, const std::vector<int>& sources,
                            double depth_min, double depth_max, const PatchMatchOptions& o) {
  // Pyramids of every image involved (level 0 = full size).
  auto pyramid = [&](const cv::Mat& img) {
    std::vector<cv::Mat> p{img};
    for (int l = 1; l < o.levels; ++l) {
      cv::Mat down;
      cv::resize(p.back(), down, cv::Size((p.back().cols + 1) / 2, (p.back().rows + 1) / 2), 0, 0, cv::INTER_AREA);
      p.push_back(down);
    }
    return p;
  };
  auto mask_pyramid = [&](const cv::Mat& m) {
    std::vector<cv::Mat> p{m};
    for (int l = 1; l < o.levels; ++l) {
      if (m.empty()) {
        p.push_back(m);
        continue;
      }
      cv::Mat down;
      cv::resize(p.back(), down, cv::Size((p.back().cols + 1) / 2, (p.back().rows + 1) / 2), 0, 0, cv::INTER_NEAREST);
      p.push_back(down);
    }
    return p;
  };
  std::vector<cv::Mat> ref_pyr = pyramid(views[ref].gray);
  std::vector<cv::Mat> ref_mask = mask_pyramid(views[ref].mask);
  std::vector<std::vector<cv::Mat>> src_pyr;
  for (int s : sources) src_pyr.push_back(pyramid(views[s].gray));

  const RigCamera& rc = views[ref].camera;
  std::unique_ptr<Searcher> prev;
  for (int level = o.levels - 1; level >= 0; --level) {
    const cv::Mat& img = ref_pyr[level];
    RigCamera cam = rc.Scaled(double(img.cols) / rc.width);
    std::vector<Source> srcs;
    for (size_t k = 0; k < sources.size(); ++k) {
      const cv::Mat& simg = src_pyr[k][level];
      const RigCamera& sc0 = views[sources[k]].camera;
      RigCamera sc = sc0.Scaled(double(simg.cols) / sc0.width);
      Source s;
      s.image = Wrap(simg);
      Eigen::Matrix3d R = sc.R * rc.R.transpose();
      Eigen::Vector3d t = sc.t - R * rc.t;
      s.A = Kf(sc) * R.cast<float>() * Kf(cam).inverse();
      s.b = Kf(sc) * t.cast<float>();
      s.centre_in_ref = (rc.R * sc.Center() + rc.t).cast<float>();
      srcs.push_back(s);
    }
    auto cur = std::make_unique<Searcher>(Wrap(img), ref_mask[level], cam, std::move(srcs), depth_min, depth_max, o,
                                          Mix(o.seed ^ (uint64_t(ref) << 32)));
    if (!prev) {
      cur->RandomInit(1000 * level);
      cur->Run(o.iterations, level, 0.5f);
    } else {
      cur->InitFrom(*prev, 1000 * level);
      cur->Run(o.fine_iterations, level, 0.05f);
    }
    prev = std::move(cur);
  }
  return prev->Estimate();
}

void FilterGeometric(const std::vector<MvsView>& views, const std::vector<std::vector<int>>& sources,
                     const PatchMatchOptions& o, std::vector<DepthEstimate>* estimates) {
  const int n = int(views.size());
  std::vector<FloatMap> filtered(n);
  for (int ref = 0; ref < n; ++ref) {
    const RigCamera& rc = views[ref].camera;
    const DepthEstimate& e = (*estimates)[ref];
    FloatMap out = e.depth;
    ParallelFor(
        e.depth.height,
        [&](int row) {
          for (int col = 0; col < e.depth.width; ++col) {
            float d = e.depth.at(row, col);
            if (d <= 0.0f) continue;
            if (e.cost.at(row, col) > o.max_cost) {
              out.at(row, col) = 0.0f;
              continue;
            }
            Eigen::Vector2d p(col + 0.5, row + 0.5);
            Eigen::Vector3d X = PixelPoint(rc, row, col, d);
            int agree = 0;
            for (int s : sources[ref]) {
              const RigCamera& sc = views[s].camera;
              const FloatMap& sd = (*estimates)[s].depth;
              Eigen::Vector2d ps;
              if (!sc.Project(X, &ps)) continue;
              int sx = int(std::floor(ps.x())), sy = int(std::floor(ps.y()));
              if (sx < 0 || sy < 0 || sx >= sd.width || sy >= sd.height) continue;
              float ds = sd.at(sy, sx);
              if (ds <= 0.0f) continue;
              Eigen::Vector3d Xs = PixelPoint(sc, sy, sx, ds);
              Eigen::Vector2d back;
              double zb = 0;
              if (!rc.Project(Xs, &back, &zb)) continue;
              if ((back - p).norm() <= o.geom_max_reproj_px && std::abs(zb - d) <= o.geom_max_rel_depth * d) ++agree;
            }
            if (agree < o.geom_min_views) out.at(row, col) = 0.0f;
          }
        },
        o.threads);
    filtered[ref] = std::move(out);
  }
  for (int ref = 0; ref < n; ++ref) {
    DepthEstimate& e = (*estimates)[ref];
    e.depth = std::move(filtered[ref]);
    for (int row = 0; row < e.depth.height; ++row)
      for (int col = 0; col < e.depth.width; ++col)
        if (e.depth.at(row, col) <= 0.0f) {
          for (int c = 0; c < 3; ++c) e.normal.at(row, col, c) = 0.0f;
          e.cost.at(row, col) = kMaxCost;
        }
  }
}

}  // namespace facerig::recon
