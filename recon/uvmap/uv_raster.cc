#include "recon/uvmap/uv_raster.h"

#include <algorithm>
#include <cmath>

#include "common/base/huge_pages.h"
#include "common/base/parallel.h"

namespace facerig::recon {

UvRaster RasterizeUv(const Mesh& m, int size, const std::vector<char>& faces) {
  UvRaster r;
  r.size = size;
  AssignHuge(&r.tri, static_cast<size_t>(size) * size, -1);
  AssignHuge(&r.bary, static_cast<size_t>(size) * size, Eigen::Vector3f(Eigen::Vector3f::Zero()));
  if (!m.has_uv() || size <= 0) return r;
  // Bin triangles by the texel rows they touch, so rows rasterise independently.
  const int nf = static_cast<int>(m.F.rows());
  std::vector<std::vector<int>> rows(size);
  auto px = [&](int f, int k) {
    Eigen::Vector2d uv = m.UV.row(m.FUV(f, k));
    return Eigen::Vector2d(uv.x() * size, (1.0 - uv.y()) * size);  // texel-space, y down
  };
  for (int f = 0; f < nf; ++f) {
    if (!faces.empty() && !faces[f]) continue;
    double y0 = std::min({px(f, 0).y(), px(f, 1).y(), px(f, 2).y()});
    double y1 = std::max({px(f, 0).y(), px(f, 1).y(), px(f, 2).y()});
    int a = std::max(0, static_cast<int>(std::floor(y0 - 0.5))), b = std::min(size - 1, static_cast<int>(std::ceil(y1)));
    for (int y = a; y <= b; ++y) rows[y].push_back(f);
  }
  ParallelFor(size, [&](int y) {
    const double cy = y + 0.5;
    for (int f : rows[y]) {
      Eigen::Vector2d p0 = px(f, 0), p1 = px(f, 1), p2 = px(f, 2);
      double det = (p1.x() - p0.x()) * (p2.y() - p0.y()) - (p2.x() - p0.x()) * (p1.y() - p0.y());
      if (std::abs(det) < 1e-14) continue;
      int x0 = std::max(0, static_cast<int>(std::floor(std::min({p0.x(), p1.x(), p2.x()}) - 0.5)));
      int x1 = std::min(size - 1, static_cast<int>(std::ceil(std::max({p0.x(), p1.x(), p2.x()}))));
      for (int x = x0; x <= x1; ++x) {
        const double cx = x + 0.5;
        double b1 = ((cx - p0.x()) * (p2.y() - p0.y()) - (p2.x() - p0.x()) * (cy - p0.y())) / det;
        double b2 = ((p1.x() - p0.x()) * (cy - p0.y()) - (cx - p0.x()) * (p1.y() - p0.y())) / det;
        double b0 = 1 - b1 - b2;
        const double eps = -1e-9;
        if (b0 < eps || b1 < eps || b2 < eps) continue;
        int i = y * size + x;
        if (r.tri[i] >= 0) continue;  // first triangle wins on shared edges
        r.tri[i] = f;
        r.bary[i] = Eigen::Vector3f(static_cast<float>(b0), static_cast<float>(b1), static_cast<float>(b2));
      }
    }
  });
  r.covered = static_cast<int>(std::count_if(r.tri.begin(), r.tri.end(), [](int t) { return t >= 0; }));
  return r;
}

int FillFromNeighbours(int size, std::vector<float>* values, std::vector<char>* valid, const std::vector<char>& mask,
                       int max_texels, int channels) {
  int filled = 0;
  std::vector<float>& v = *values;
  std::vector<char>& ok = *valid;
  // Only texels that may be filled are visited: invalid ones inside the mask.
  std::vector<int> todo;
  for (int i = 0; i < size * size; ++i) {
    if (!ok[i] && (mask.empty() || mask[i])) todo.push_back(i);
  }
  std::vector<float> sum(channels);
  for (int pass = 0; pass < max_texels && !todo.empty(); ++pass) {
    std::vector<std::pair<int, std::vector<float>>> add;
    std::vector<int> left;
    for (int i : todo) {
      const int x = i % size, y = i / size;
      std::fill(sum.begin(), sum.end(), 0.f);
      int n = 0;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          int xx = x + dx, yy = y + dy;
          if (xx < 0 || yy < 0 || xx >= size || yy >= size) continue;
          int j = yy * size + xx;
          if (!ok[j]) continue;
          for (int c = 0; c < channels; ++c) sum[c] += v[static_cast<size_t>(j) * channels + c];
          ++n;
        }
      }
      if (n == 0) {
        left.push_back(i);
        continue;
      }
      for (float& s : sum) s /= static_cast<float>(n);
      add.emplace_back(i, sum);
    }
    if (add.empty()) break;
    for (auto& [i, val] : add) {
      for (int c = 0; c < channels; ++c) v[static_cast<size_t>(i) * channels + c] = val[c];
      ok[i] = 1;
    }
    filled += static_cast<int>(add.size());
    todo.swap(left);
  }
  return filled;
}

double SampleBilinear(const std::vector<float>& map, int size, double u, double v) {
  double x = u * size - 0.5, y = (1.0 - v) * size - 0.5;
  int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  double fx = x - x0, fy = y - y0;
  auto at = [&](int xx, int yy) {
    xx = std::clamp(xx, 0, size - 1);
    yy = std::clamp(yy, 0, size - 1);
    return static_cast<double>(map[static_cast<size_t>(yy) * size + xx]);
  };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) + fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
}

}  // namespace facerig::recon
