#include "recon/mvs/mvs.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <unordered_map>

#include "common/base/parallel.h"
#include "common/base/time.h"
#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "recon/mvs/colmap_format.h"
#include "recon/mvs/colmap_runner.h"

namespace facerig::recon {
namespace fs = std::filesystem;
namespace {

// Undistorts `photo` onto a pinhole camera with the same intrinsics and size.
void Undistort(const Photo& photo, RigCamera* cam, cv::Mat* rgb_out) {
  const RigCamera& c = photo.camera;
  cv::Mat src(photo.height, photo.width, CV_8UC3, const_cast<uint8_t*>(photo.rgb.data()));
  *cam = c;
  cam->k1 = cam->k2 = cam->p1 = cam->p2 = cam->k3 = 0;
  if (!c.HasDistortion()) {
    *rgb_out = src.clone();
    return;
  }
  // OpenCV puts the centre of pixel (0, 0) at (0, 0): its principal point is ours - 0.5.
  cv::Matx33d K(c.fx, 0, c.cx - 0.5, 0, c.fy, c.cy - 0.5, 0, 0, 1);
  cv::Mat dist = (cv::Mat_<double>(1, 5) << c.k1, c.k2, c.p1, c.p2, c.k3);
  cv::Mat map1, map2;
  cv::initUndistortRectifyMap(K, dist, cv::Matx33d::eye(), K, src.size(), CV_32FC1, map1, map2);
  cv::remap(src, *rgb_out, map1, map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
}

cv::Mat Foreground(const cv::Mat& gray8, double threshold, int erode_px) {
  cv::Mat mask;
  if (threshold < 0) {
    cv::Mat blurred;
    cv::GaussianBlur(gray8, blurred, cv::Size(5, 5), 0);
    cv::threshold(blurred, mask, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  } else {
    cv::threshold(gray8, mask, threshold * 255.0, 255, cv::THRESH_BINARY);
  }
  if (erode_px > 0)
    cv::erode(mask, mask, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * erode_px + 1, 2 * erode_px + 1)));
  return mask;
}

// Track seeds on a grid of each view's filtered depth map, observed by the view and by every source
// whose depth agrees at the point's projection (the geometric filter's test).
std::vector<Track> MakeTracks(const std::vector<MvsView>& views, const std::vector<std::vector<int>>& sources,
                              const std::vector<DepthEstimate>& est, const std::vector<cv::Mat>& rgb, int stride,
                              const PatchMatchOptions& pm) {
  std::vector<Track> tracks;
  for (size_t v = 0; v < views.size(); ++v) {
    const RigCamera& rc = views[v].camera;
    const FloatMap& d = est[v].depth;
    for (int row = stride / 2; row < d.height; row += stride)
      for (int col = stride / 2; col < d.width; col += stride) {
        float z = d.at(row, col);
        if (z <= 0) continue;
        Track t;
        t.X = PixelPoint(rc, row, col, z);
        const cv::Vec3b px = rgb[v].at<cv::Vec3b>(row, col);
        t.rgb = {px[0], px[1], px[2]};
        t.observations.push_back({int(v), Eigen::Vector2d(col + 0.5, row + 0.5)});
        for (int s : sources[v]) {
          const RigCamera& sc = views[s].camera;
          Eigen::Vector2d ps;
          double zs = 0;
          if (!sc.Project(t.X, &ps, &zs)) continue;
          int sx = int(std::floor(ps.x())), sy = int(std::floor(ps.y()));
          const FloatMap& sd = est[s].depth;
          if (sx < 0 || sy < 0 || sx >= sd.width || sy >= sd.height) continue;
          float dz = sd.at(sy, sx);
          if (dz <= 0 || std::abs(dz - zs) > pm.geom_max_rel_depth * zs) continue;
          t.observations.push_back({s, ps});
        }
        if (t.observations.size() >= 2) tracks.push_back(std::move(t));
      }
  }
  return tracks;
}

std::string Num(double v) { return fmt::format("{}", v); }

}  // namespace

Mesh CropToPoints(const Mesh& m, const std::vector<FusedPoint>& pts, double dist) {
  const double cell = dist;
  auto key = [&](const Eigen::Vector3d& p) {
    int64_t x = int64_t(std::floor(p.x() / cell)), y = int64_t(std::floor(p.y() / cell)),
            z = int64_t(std::floor(p.z() / cell));
    return (x * 73856093) ^ (y * 19349663) ^ (z * 83492791);
  };
  std::unordered_multimap<int64_t, int> grid;
  grid.reserve(pts.size());
  for (int i = 0; i < int(pts.size()); ++i) grid.emplace(key(pts[i].X.cast<double>()), i);
  auto near = [&](const Eigen::Vector3d& p) {
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          Eigen::Vector3d q = p + cell * Eigen::Vector3d(dx, dy, dz);
          auto [b, e] = grid.equal_range(key(q));
          for (auto it = b; it != e; ++it)
            if ((pts[it->second].X.cast<double>() - p).squaredNorm() <= dist * dist) return true;
        }
    return false;
  };
  std::vector<char> vnear(m.V.rows());
  ParallelFor(int(m.V.rows()), [&](int i) { vnear[i] = near(m.V.row(i).transpose()); });
  std::vector<int> faces;
  for (int f = 0; f < m.F.rows(); ++f)
    if (vnear[m.F(f, 0)] && vnear[m.F(f, 1)] && vnear[m.F(f, 2)]) faces.push_back(f);
  // Components by union-find over vertices.
  std::vector<int> parent(m.V.rows());
  std::iota(parent.begin(), parent.end(), 0);
  std::function<int(int)> find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (int f : faces)
    for (int k = 1; k < 3; ++k) parent[find(m.F(f, k))] = find(m.F(f, 0));
  std::unordered_map<int, int> size;
  int largest = 0;
  for (int f : faces) largest = std::max(largest, ++size[find(m.F(f, 0))]);
  Mesh out;
  std::vector<int> remap(m.V.rows(), -1);
  std::vector<Eigen::Vector3i> F;
  int nv = 0;
  for (int f : faces) {
    if (size[find(m.F(f, 0))] * 10 < largest) continue;
    Eigen::Vector3i tri;
    for (int k = 0; k < 3; ++k) {
      int v = m.F(f, k);
      if (remap[v] < 0) remap[v] = nv++;
      tri[k] = remap[v];
    }
    F.push_back(tri);
  }
  out.V.resize(nv, 3);
  for (int v = 0; v < m.V.rows(); ++v)
    if (remap[v] >= 0) out.V.row(remap[v]) = m.V.row(v);
  out.F.resize(int(F.size()), 3);
  for (int f = 0; f < int(F.size()); ++f) out.F.row(f) = F[f].transpose();
  return out;
}

Status MvsOptions::Check() const {
  FR_RETURN_IF_ERROR(patch_match.Check());
  auto bad = [](const std::string& what) { return MakeError(ErrorCode::kInvalidArgument, "mvs: " + what); };
  if (colmap.empty()) return bad("colmap (the executable) must not be empty");
  if (!(mask_threshold < 1)) return bad("mask_threshold must be < 1 (or -1 for Otsu)");
  if (mask_erode_px < 0 || mask_erode_px > 50) return bad("mask_erode_px must be in [0, 50]");
  if (track_stride_px < 1) return bad("track_stride_px must be >= 1");
  if (fusion_min_pixels < 1) return bad("fusion_min_pixels must be >= 1");
  if (!(fusion_max_reproj_px > 0) || !(fusion_max_depth_error > 0) || !(fusion_max_normal_deg > 0))
    return bad("fusion thresholds must be > 0");
  if (poisson_depth != 0 && (poisson_depth < 5 || poisson_depth > 16))
    return bad("poisson_depth must be 0 (from the sampling) or in [5, 16]");
  if (!(poisson_cell_px > 0)) return bad("poisson_cell_px must be > 0");
  if (poisson_min_depth < 5 || poisson_max_depth > 16 || poisson_min_depth > poisson_max_depth)
    return bad("poisson_min_depth / poisson_max_depth must satisfy 5 <= min <= max <= 16");
  if (!(poisson_trim >= 0)) return bad("poisson_trim must be >= 0");
  if (!(crop_distance_mm > 0)) return bad("crop_distance_mm must be > 0");
  return OkStatus();
}

nlohmann::json MvsOptions::ToJson() const {
  const PatchMatchOptions& p = patch_match;
  return {{"depth_engine", DepthEngineName(depth_engine)},
          {"patch_match",
           {{"window_radius", p.window_radius},
            {"window_step", p.window_step},
            {"sigma_color", p.sigma_color},
            {"sigma_spatial", p.sigma_spatial},
            {"iterations", p.iterations},
            {"fine_iterations", p.fine_iterations},
            {"levels", p.levels},
            {"num_sources", p.num_sources},
            {"top_k", p.top_k},
            {"min_angle_deg", p.min_angle_deg},
            {"max_angle_deg", p.max_angle_deg},
            {"scene_radius_mm", p.scene_radius_mm},
            {"max_cost", p.max_cost},
            {"geom_max_reproj_px", p.geom_max_reproj_px},
            {"geom_max_rel_depth", p.geom_max_rel_depth},
            {"geom_min_views", p.geom_min_views},
            {"seed", p.seed}}},
          {"mask_threshold", mask_threshold},
          {"mask_erode_px", mask_erode_px},
          {"track_stride_px", track_stride_px},
          {"fusion_min_pixels", fusion_min_pixels},
          {"fusion_max_reproj_px", fusion_max_reproj_px},
          {"fusion_max_depth_error", fusion_max_depth_error},
          {"fusion_max_normal_deg", fusion_max_normal_deg},
          {"poisson_depth", poisson_depth},
          {"poisson_cell_px", poisson_cell_px},
          {"poisson_min_depth", poisson_min_depth},
          {"poisson_max_depth", poisson_max_depth},
          {"poisson_trim", poisson_trim},
          {"crop_distance_mm", crop_distance_mm}};
}

nlohmann::json MvsReport::ToJson() const {
  nlohmann::json v = nlohmann::json::array();
  for (const auto& r : views)
    v.push_back({{"name", r.name},
                 {"sources", r.sources},
                 {"seconds", r.seconds},
                 {"foreground_fraction", r.foreground_fraction},
                 {"valid_fraction", r.valid_fraction}});
  return {{"workspace", workspace.string()},
          {"colmap", colmap_version},
          {"image_size", {width, height}},
          {"seconds",
           {{"undistort", undistort_seconds},
            {"depth", depth_seconds},
            {"fusion", fusion_seconds},
            {"mesh", mesh_seconds}}},
          {"tracks", tracks},
          {"fused_points", fused_points},
          {"poisson_depth", poisson_depth},
          {"poisson_cell_mm", poisson_cell_mm},
          {"footprint_mm", footprint_mm},
          {"poisson_vertices", poisson_vertices},
          {"poisson_non_finite_dropped", poisson_non_finite},
          {"scan_vertices", scan_vertices},
          {"scan_faces", scan_faces},
          {"views", v}};
}

Result<std::vector<FusedPoint>> ReadFusedPly(const fs::path& path) {
  FR_ASSIGN_OR_RETURN(std::string bytes, ReadFile(path));
  size_t end = bytes.find("end_header\n");
  if (bytes.rfind("ply\n", 0) != 0 || end == std::string::npos)
    return MakeError(ErrorCode::kCorrupt, path.string() + ": not a PLY file");
  std::stringstream hs(bytes.substr(0, end));
  std::string line, format;
  size_t count = 0;
  std::vector<std::pair<std::string, std::string>> props;  // (type, name) of the vertex element
  bool in_vertex = false;
  while (std::getline(hs, line)) {
    std::stringstream ls(line);
    std::string w;
    ls >> w;
    if (w == "format")
      ls >> format;
    else if (w == "element") {
      std::string name;
      ls >> name;
      in_vertex = name == "vertex";
      if (in_vertex) ls >> count;
    } else if (w == "property" && in_vertex) {
      std::string type, name;
      ls >> type >> name;
      props.push_back({type, name});
    }
  }
  const std::vector<std::string> want = {"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"};
  if (props.size() != want.size())
    return MakeError(ErrorCode::kCorrupt, path.string() + ": expected COLMAP's x y z nx ny nz red green blue");
  for (size_t i = 0; i < want.size(); ++i)
    if (props[i].second != want[i])
      return MakeError(ErrorCode::kCorrupt, path.string() + ": unexpected property " + props[i].second);
  std::vector<FusedPoint> out(count);
  const char* p = bytes.data() + end + 11;
  if (format == "binary_little_endian") {
    const size_t rec = 6 * 4 + 3;
    if (bytes.size() - (end + 11) < count * rec) return MakeError(ErrorCode::kCorrupt, path.string() + ": truncated");
    for (size_t i = 0; i < count; ++i, p += rec) {
      float f[6];
      std::memcpy(f, p, sizeof f);
      out[i].X = {f[0], f[1], f[2]};
      out[i].normal = {f[3], f[4], f[5]};
      std::memcpy(out[i].rgb, p + 24, 3);
    }
  } else if (format == "ascii") {
    std::stringstream ds(bytes.substr(end + 11));
    for (size_t i = 0; i < count; ++i) {
      int r, g, b;
      if (!(ds >> out[i].X.x() >> out[i].X.y() >> out[i].X.z() >> out[i].normal.x() >> out[i].normal.y() >>
            out[i].normal.z() >> r >> g >> b))
        return MakeError(ErrorCode::kCorrupt, path.string() + ": truncated");
      out[i].rgb[0] = uint8_t(r), out[i].rgb[1] = uint8_t(g), out[i].rgb[2] = uint8_t(b);
    }
  } else {
    return MakeError(ErrorCode::kCorrupt, path.string() + ": unsupported PLY format " + format);
  }
  return out;
}

int AutoPoissonDepth(const std::vector<FusedPoint>& points, const std::vector<RigCamera>& cameras, const MvsOptions& o,
                     double* cell_mm, double* footprint_mm) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::max()), hi = -lo,
                  centroid = Eigen::Vector3d::Zero();
  for (const auto& p : points) {
    Eigen::Vector3d x = p.X.cast<double>();
    lo = lo.cwiseMin(x);
    hi = hi.cwiseMax(x);
    centroid += x;
  }
  if (!points.empty()) centroid /= double(points.size());
  std::vector<double> fp;
  for (const auto& c : cameras)
    if (c.fx > 0) fp.push_back((c.Center() - centroid).norm() / c.fx);
  double footprint = 0;
  if (!fp.empty()) {
    const size_t k = fp.size() / 10;  // the finest tenth of the views (robust to one odd camera)
    std::nth_element(fp.begin(), fp.begin() + k, fp.end());
    footprint = fp[k];
  }
  const double box = points.empty() ? 0 : 1.1 * (hi - lo).maxCoeff();
  int depth = o.poisson_min_depth;
  if (footprint > 0)
    while (depth < o.poisson_max_depth && box / std::ldexp(1.0, depth) > o.poisson_cell_px * footprint) ++depth;
  if (cell_mm) *cell_mm = box / std::ldexp(1.0, depth);
  if (footprint_mm) *footprint_mm = footprint;
  return depth;
}

const char* DepthEngineName(DepthEngine e) { return e == DepthEngine::kColmap ? "colmap" : "facerig"; }

namespace {

// A view's depth range: its depth of the scene centre +- scene_radius_mm, at least 1 mm.
std::pair<double, double> DepthRange(const RigCamera& c, const Eigen::Vector3d& centre, const PatchMatchOptions& pm) {
  double zc = c.ToCamera(centre).z();
  return {std::max(1.0, zc - pm.scene_radius_mm), zc + pm.scene_radius_mm};
}

// DepthEngine::kColmap: `colmap patch_match_stereo` on the workspace (sources from patch-match.cfg,
// one depth range for all views: the widest of ours), then its geometric maps read back.
Status ColmapDepthMaps(const MvsOptions& o, const fs::path& ws, const std::vector<RigCamera>& cams,
                       const std::vector<std::string>& names, const Eigen::Vector3d& centre,
                       const PatchMatchOptions& pm, std::vector<DepthEstimate>* est) {
  FR_RETURN_IF_ERROR(WriteDenseModel(ws / "sparse", cams, names, {}));
  double dmin = 1e30, dmax = 0;
  for (const auto& c : cams) {
    auto [lo, hi] = DepthRange(c, centre, pm);
    dmin = std::min(dmin, lo);
    dmax = std::max(dmax, hi);
  }
  const fs::path log = ws / "logs/patch_match_stereo.log";
  auto run = RunColmap(
      o.colmap,
      {"patch_match_stereo",
       {"--workspace_path", ws.string(), "--workspace_format", "COLMAP", "--PatchMatchStereo.depth_min", Num(dmin),
        "--PatchMatchStereo.depth_max", Num(dmax), "--PatchMatchStereo.window_radius", std::to_string(pm.window_radius),
        "--PatchMatchStereo.geom_consistency", "true", "--PatchMatchStereo.max_image_size", "-1"}},
      log);
  if (!run.ok()) {
    auto text = ReadFile(log);
    if (text.ok() && text->find("requires CUDA") != std::string::npos)
      return MakeError(ErrorCode::kFailedPrecondition,
                       fmt::format("mvs: --depth-engine colmap needs a COLMAP built with CUDA, and {} has none "
                                   "(\"Dense stereo reconstruction requires CUDA\", {}); use --depth-engine facerig "
                                   "(the default) or --colmap with a CUDA build",
                                   o.colmap, log.string()));
    return run.error().WithContext("mvs: colmap patch_match_stereo (--depth-engine colmap)");
  }
  for (size_t i = 0; i < names.size(); ++i) {
    const std::string file = names[i] + ".geometric.bin";
    auto depth = ReadColmapMap(ws / "stereo/depth_maps" / file);
    if (!depth.ok()) return depth.error().WithContext("mvs: colmap patch_match_stereo's depth map of " + names[i]);
    auto normal = ReadColmapMap(ws / "stereo/normal_maps" / file);
    if (!normal.ok()) return normal.error().WithContext("mvs: colmap patch_match_stereo's normal map of " + names[i]);
    if (depth->width != cams[i].width || depth->height != cams[i].height || depth->channels != 1 ||
        normal->width != depth->width || normal->height != depth->height || normal->channels != 3)
      return MakeError(ErrorCode::kCorrupt,
                       fmt::format("mvs: colmap patch_match_stereo's maps of {} are {}x{}x{} / {}x{}x{}, the image is "
                                   "{}x{}",
                                   names[i], depth->width, depth->height, depth->channels, normal->width,
                                   normal->height, normal->channels, cams[i].width, cams[i].height));
    DepthEstimate& e = (*est)[i];
    e.depth = std::move(*depth);
    e.normal = std::move(*normal);
    e.cost = FloatMap(e.depth.width, e.depth.height, 1, 0.0f);  // COLMAP keeps its costs to itself
  }
  return OkStatus();
}

}  // namespace

Result<MvsReport> RunMvs(const std::vector<Photo>& photos, const fs::path& ws, const MvsOptions& o, Mesh* scan,
                         const MvsProgress& progress) {
  FR_RETURN_IF_ERROR(o.Check());
  if (photos.size() < 3)
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("mvs: {} photos; need at least 3", photos.size()));
  MvsReport rep;
  rep.workspace = ws;
  FR_ASSIGN_OR_RETURN(rep.colmap_version, ColmapVersion(o.colmap));
  for (const char* d :
       {"images", "sparse", "stereo/depth_maps", "stereo/normal_maps", "stereo/consistency_graphs", "logs"})
    FR_RETURN_IF_ERROR(MakeDirsDurable(ws / d));
  PatchMatchOptions pm = o.patch_match;
  pm.threads = o.threads;
  const int n = int(photos.size());

  // 1. Undistort, masks.
  Stopwatch t0;
  std::vector<MvsView> views(n);
  std::vector<cv::Mat> rgb(n);
  std::vector<std::string> names(n);
  std::vector<Status> errors(n);
  ParallelFor(
      n,
      [&](int i) {
        Undistort(photos[i], &views[i].camera, &rgb[i]);
        names[i] = ImageName(photos[i].camera);
        cv::Mat gray8;
        cv::cvtColor(rgb[i], gray8, cv::COLOR_RGB2GRAY);
        gray8.convertTo(views[i].gray, CV_32F, 1.0 / 255.0);
        views[i].mask = Foreground(gray8, o.mask_threshold, o.mask_erode_px);
        std::vector<uint8_t> buf(rgb[i].data, rgb[i].data + rgb[i].total() * 3);
        auto jpeg = EncodeJpegRgb(buf, rgb[i].cols, rgb[i].rows, 95);
        errors[i] = jpeg.ok() ? AtomicWriteFile(ws / "images" / names[i], *jpeg) : Status(jpeg.error());
      },
      o.threads);
  for (int i = 0; i < n; ++i)
    if (!errors[i].ok()) return errors[i].error().WithContext("mvs: undistort " + names[i]);
  rep.undistort_seconds = t0.s();
  for (const auto& v : views) {
    rep.width = std::max(rep.width, v.camera.width);
    rep.height = std::max(rep.height, v.camera.height);
  }

  // 2. Sources and depth ranges from the rig's geometry.
  std::vector<RigCamera> cams;
  for (const auto& v : views) cams.push_back(v.camera);
  Eigen::Vector3d centre = ConvergencePoint(cams);
  std::vector<std::vector<int>> sources(n);
  for (int i = 0; i < n; ++i) {
    sources[i] = SelectSources(cams, i, centre, pm);
    if (sources[i].empty())
      return MakeError(ErrorCode::kFailedPrecondition,
                       fmt::format("mvs: view {} has no source view between {} and {} deg (patch match "
                                   "min_angle_deg/max_angle_deg)",
                                   names[i], pm.min_angle_deg, pm.max_angle_deg));
  }

  // The sources as COLMAP reads them (both engines: a CUDA COLMAP can rerun the depth stage here).
  FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "stereo/patch-match.cfg", [&] {
    std::string s;
    for (int i = 0; i < n; ++i) {
      s += names[i] + "\n";
      for (size_t k = 0; k < sources[i].size(); ++k) s += (k ? ", " : "") + names[sources[i][k]];
      s += "\n";
    }
    return s;
  }()));

  // 3. Depth maps.
  t0 = Stopwatch();
  std::vector<DepthEstimate> est(n);
  rep.views.resize(n);
  for (int i = 0; i < n; ++i) {
    rep.views[i].name = names[i];
    for (int s : sources[i]) rep.views[i].sources.push_back(names[s]);
    rep.views[i].foreground_fraction = double(cv::countNonZero(views[i].mask)) / double(views[i].mask.total());
  }
  if (o.depth_engine == DepthEngine::kColmap) {
    FR_RETURN_IF_ERROR(ColmapDepthMaps(o, ws, cams, names, centre, pm, &est));
  } else {
    for (int i = 0; i < n; ++i) {  // one view after another, each on every core
      Stopwatch tv;
      auto [dmin, dmax] = DepthRange(cams[i], centre, pm);
      est[i] = EstimateDepth(views, i, sources[i], dmin, dmax, pm);
      rep.views[i].seconds = tv.s();
      if (progress) progress("depth", i + 1, n);
      spdlog::debug("mvs: depth {} ({}/{}) in {:.1f} s", names[i], i + 1, n, rep.views[i].seconds);
    }
    FilterGeometric(views, sources, pm, &est);
  }
  rep.depth_seconds = t0.s();
  for (int i = 0; i < n; ++i) {
    size_t valid = 0;
    for (float d : est[i].depth.data) valid += d > 0;
    double fg = rep.views[i].foreground_fraction * double(views[i].mask.total());
    rep.views[i].valid_fraction = fg > 0 ? double(valid) / fg : 0.0;
    if (o.depth_engine == DepthEngine::kColmap) continue;  // COLMAP wrote them
    std::string file = names[i] + ".geometric.bin";
    FR_RETURN_IF_ERROR(WriteColmapMap(ws / "stereo/depth_maps" / file, est[i].depth));
    FR_RETURN_IF_ERROR(WriteColmapMap(ws / "stereo/normal_maps" / file, est[i].normal));
  }

  // 4. Sparse model with tracks, fusion.cfg.
  std::vector<Track> tracks = MakeTracks(views, sources, est, rgb, o.track_stride_px, pm);
  rep.tracks = tracks.size();
  FR_RETURN_IF_ERROR(WriteDenseModel(ws / "sparse", cams, names, tracks));
  std::string cfg;
  for (const auto& nm : names) cfg += nm + "\n";
  FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "stereo/fusion.cfg", cfg));

  // 5. COLMAP fusion and Poisson meshing.
  if (progress) progress("fusion", 0, 1);
  const std::string threads = std::to_string(o.threads > 0 ? o.threads : -1);
  FR_ASSIGN_OR_RETURN(
      ColmapRun fusion,
      RunColmap(o.colmap,
                {"stereo_fusion",
                 {"--workspace_path", ws.string(), "--workspace_format", "COLMAP", "--input_type", "geometric",
                  "--output_path", (ws / "fused.ply").string(), "--StereoFusion.min_num_pixels",
                  std::to_string(o.fusion_min_pixels), "--StereoFusion.max_reproj_error", Num(o.fusion_max_reproj_px),
                  "--StereoFusion.max_depth_error", Num(o.fusion_max_depth_error), "--StereoFusion.max_normal_error",
                  Num(o.fusion_max_normal_deg), "--StereoFusion.num_threads", threads}},
                ws / "logs/stereo_fusion.log"));
  rep.fusion_seconds = fusion.seconds;
  FR_ASSIGN_OR_RETURN(std::vector<FusedPoint> fused, ReadFusedPly(ws / "fused.ply"));
  rep.fused_points = fused.size();
  if (fused.empty())
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("mvs: colmap stereo_fusion fused no point from {} depth maps ({} tracks); see {}", n,
                                 rep.tracks, fusion.log.string()));
  if (progress) progress("mesh", 0, 1);
  {
    double cell = 0;
    int auto_depth = AutoPoissonDepth(fused, cams, o, &cell, &rep.footprint_mm);
    rep.poisson_depth = o.poisson_depth > 0 ? o.poisson_depth : auto_depth;
    rep.poisson_cell_mm = cell * std::ldexp(1.0, auto_depth - rep.poisson_depth);
    spdlog::info("mvs: Poisson octree depth {} (cell {:.3f} mm; pixel footprint {:.3f} mm{})", rep.poisson_depth,
                 rep.poisson_cell_mm, rep.footprint_mm, o.poisson_depth > 0 ? ", --poisson-depth" : "");
  }
  FR_ASSIGN_OR_RETURN(ColmapRun mesh, RunColmap(o.colmap,
                                                {"poisson_mesher",
                                                 {"--input_path", (ws / "fused.ply").string(), "--output_path",
                                                  (ws / "meshed-poisson.ply").string(), "--PoissonMeshing.depth",
                                                  std::to_string(rep.poisson_depth), "--PoissonMeshing.trim",
                                                  Num(o.poisson_trim), "--PoissonMeshing.num_threads", threads}},
                                                ws / "logs/poisson_mesher.log"));
  ReadOptions ro;
  ro.unit = LengthUnit::kMillimetre;
  ro.drop_non_finite = true;  // poisson_mesher writes the odd NaN vertex (seen on 1 of 20 sim captures)
  ReadInfo pinfo;
  auto poisson = ReadMesh(ws / "meshed-poisson.ply", ro, &pinfo);
  if (!poisson.ok())
    return poisson.error().WithContext("mvs: colmap poisson_mesher output (log " + mesh.log.string() + ")");
  rep.poisson_vertices = int(poisson->V.rows());
  rep.poisson_non_finite = pinfo.dropped_non_finite;
  Stopwatch t1;
  *scan = CropToPoints(*poisson, fused, o.crop_distance_mm);
  rep.mesh_seconds = mesh.seconds + t1.s();
  rep.scan_vertices = int(scan->V.rows());
  rep.scan_faces = int(scan->F.rows());
  if (scan->F.rows() == 0)
    return MakeError(ErrorCode::kFailedPrecondition,
                     "mvs: the Poisson surface has no face near the fused points (crop_distance_mm)");
  FR_RETURN_IF_ERROR(AtomicWriteFile(ws / "mvs_report.json", rep.ToJson().dump(2)));
  return rep;
}

}  // namespace facerig::recon
