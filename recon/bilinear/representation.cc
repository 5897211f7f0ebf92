#include "recon/bilinear/representation.h"

#include <fmt/format.h>

#include <algorithm>
#include <opencv2/imgproc.hpp>

#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"

namespace facerig::recon {

double CurveRow::FractionWithin(double mm) const {
  if (errors_mm.empty()) return 0;
  return static_cast<double>(std::upper_bound(errors_mm.begin(), errors_mm.end(), mm) - errors_mm.begin()) /
         static_cast<double>(errors_mm.size());
}

Result<std::vector<CurveRow>> RepresentationPower(const BilinearModel& model,
                                                  const std::vector<Eigen::MatrixXd>& meshes,
                                                  const std::vector<int>& ranks, const std::vector<int>& mask,
                                                  const FitOptions& options) {
  if (meshes.empty()) return MakeError(ErrorCode::kInvalidArgument, "representation: no held-out meshes");
  std::vector<CurveRow> rows;
  for (int k : ranks) {
    if (k < 1 || k > model.rank()) {
      return MakeError(
          ErrorCode::kInvalidArgument,
          fmt::format("representation: rank {} outside 1..{} (the model's identity rank)", k, model.rank()));
    }
    CurveRow row;
    row.rank = k;
    FitOptions o = options;
    o.identity_rank = k;
    FR_ASSIGN_OR_RETURN(auto core, MakeMaskedCore(model, mask, k));  // once per rank, for every mesh
    for (const auto& Y : meshes) {
      FR_ASSIGN_OR_RETURN(auto fit, FitBilinear(model, core, Y, o));
      if (mask.empty()) {
        row.errors_mm.insert(row.errors_mm.end(), fit.per_vertex_mm.begin(), fit.per_vertex_mm.end());
      } else {
        for (int v : mask) row.errors_mm.push_back(fit.per_vertex_mm[v]);
      }
    }
    std::sort(row.errors_mm.begin(), row.errors_mm.end());
    double s = 0;
    for (double e : row.errors_mm) s += e;
    row.mean_mm = s / static_cast<double>(row.errors_mm.size());
    row.median_mm = row.errors_mm[row.errors_mm.size() / 2];
    row.p90_mm = row.errors_mm[row.errors_mm.size() * 9 / 10];
    rows.push_back(std::move(row));
  }
  return rows;
}

Status WriteCurvePng(const std::filesystem::path& path, const std::vector<CurveRow>& rows, double max_mm) {
  if (max_mm <= 0) {  // auto: past every row's 95th percentile
    max_mm = 0.5;
    for (const auto& r : rows) {
      if (!r.errors_mm.empty()) max_mm = std::max(max_mm, r.errors_mm[r.errors_mm.size() * 95 / 100] * 1.1);
    }
    max_mm = std::ceil(max_mm * 2) / 2;
  }
  const int W = 720, H = 480, x0 = 70, y0 = 420, x1 = 690, y1 = 30;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  const cv::Scalar axis(60, 60, 60), grid(225, 225, 225);
  auto px = [&](double mm) { return x0 + static_cast<int>((x1 - x0) * std::clamp(mm / max_mm, 0.0, 1.0)); };
  auto py = [&](double f) { return y0 - static_cast<int>((y0 - y1) * f); };
  for (int i = 0; i <= 10; ++i) {
    cv::line(img, {x0, py(i / 10.0)}, {x1, py(i / 10.0)}, grid, 1);
    cv::putText(img, fmt::format("{:.1f}", i / 10.0), {x0 - 40, py(i / 10.0) + 5}, cv::FONT_HERSHEY_SIMPLEX, 0.4, axis,
                1);
  }
  // x ticks at a round step giving 5 to 10 intervals.
  double step = 0.1;
  for (double c : {0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 2.5, 5.0}) {
    if (max_mm / c <= 10) {
      step = c;
      break;
    }
  }
  for (double mm = 0; mm <= max_mm + 1e-9; mm += step) {
    cv::line(img, {px(mm), y0}, {px(mm), y1}, grid, 1);
    cv::putText(img, fmt::format("{:g}", mm), {px(mm) - 8, y0 + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.4, axis, 1);
  }
  cv::rectangle(img, {x0, y1}, {x1, y0}, axis, 1);
  cv::putText(img, "error (mm)", {(x0 + x1) / 2 - 40, y0 + 42}, cv::FONT_HERSHEY_SIMPLEX, 0.5, axis, 1);
  cv::putText(img, "fraction of face vertices", {8, y1 - 10}, cv::FONT_HERSHEY_SIMPLEX, 0.5, axis, 1);
  // Ten distinguishable line colours (BGR), repeated beyond ten rows.
  const cv::Scalar colours[] = {{200, 60, 30}, {30, 140, 30}, {30, 60, 200}, {150, 30, 150}, {20, 150, 170},
                                {90, 90, 90},  {0, 140, 255}, {140, 90, 20}, {120, 20, 70},  {60, 170, 110}};
  constexpr size_t kColours = sizeof(colours) / sizeof(colours[0]);
  for (size_t r = 0; r < rows.size(); ++r) {
    const cv::Scalar c = colours[r % kColours];
    cv::Point prev{px(0), py(rows[r].FractionWithin(0))};
    for (int i = 1; i <= 300; ++i) {
      const double mm = max_mm * i / 300;
      cv::Point p{px(mm), py(rows[r].FractionWithin(mm))};
      cv::line(img, prev, p, c, 2, cv::LINE_AA);
      prev = p;
    }
    // The legend in the lower right, where cumulative curves do not go.
    const int ly = y0 - 20 - 22 * static_cast<int>(rows.size() - 1 - r);
    cv::line(img, {x1 - 300, ly}, {x1 - 270, ly}, c, 2);
    cv::putText(img, fmt::format("{} identity params: mean {:.2f} mm", rows[r].rank, rows[r].mean_mm),
                {x1 - 263, ly + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.45, axis, 1);
  }
  std::vector<uint8_t> rgb(static_cast<size_t>(W) * H * 3);
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const cv::Vec3b& b = img.at<cv::Vec3b>(y, x);  // stored as given: (r, g, b) channel order here
      for (int c = 0; c < 3; ++c) rgb[(static_cast<size_t>(y) * W + x) * 3 + c] = b[c];
    }
  }
  FR_ASSIGN_OR_RETURN(auto png, EncodePngRgb8(rgb, W, H));
  return AtomicWriteFile(path, png);
}

}  // namespace facerig::recon
