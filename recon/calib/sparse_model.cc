#include "recon/calib/sparse_model.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <sstream>

#include "common/fs/atomic_file.h"

namespace facerig::recon {

namespace fs = std::filesystem;

namespace {
Result<RigCamera> ParseCamera(const std::string& model, int w, int h, const std::vector<double>& p) {
  RigCamera c;
  c.width = w;
  c.height = h;
  auto need = [&](size_t n) { return p.size() >= n; };
  if (model == "PINHOLE" && need(4)) {
    c.fx = p[0], c.fy = p[1], c.cx = p[2], c.cy = p[3];
  } else if (model == "SIMPLE_RADIAL" && need(4)) {
    c.fx = c.fy = p[0], c.cx = p[1], c.cy = p[2], c.k1 = p[3];
  } else if (model == "RADIAL" && need(5)) {
    c.fx = c.fy = p[0], c.cx = p[1], c.cy = p[2], c.k1 = p[3], c.k2 = p[4];
  } else if (model == "OPENCV" && need(8)) {
    c.fx = p[0], c.fy = p[1], c.cx = p[2], c.cy = p[3], c.k1 = p[4], c.k2 = p[5], c.p1 = p[6], c.p2 = p[7];
  } else if (model == "FULL_OPENCV" && need(12)) {
    if (p[9] != 0 || p[10] != 0 || p[11] != 0) {
      return MakeError(ErrorCode::kCorrupt, "FULL_OPENCV with rational terms k4..k6 is not supported");
    }
    c.fx = p[0], c.fy = p[1], c.cx = p[2], c.cy = p[3], c.k1 = p[4], c.k2 = p[5], c.p1 = p[6], c.p2 = p[7];
    c.k3 = p[8];
  } else {
    return MakeError(ErrorCode::kCorrupt,
                     fmt::format("camera model {} with {} parameters is not supported", model, p.size()));
  }
  return c;
}
}  // namespace

Result<SparseModel> ReadSparseModel(const fs::path& dir) {
  SparseModel m;
  FR_ASSIGN_OR_RETURN(std::string cam_text, ReadFile(dir / "cameras.txt"));
  FR_ASSIGN_OR_RETURN(std::string img_text, ReadFile(dir / "images.txt"));
  FR_ASSIGN_OR_RETURN(std::string pts_text, ReadFile(dir / "points3D.txt"));
  auto corrupt = [&](const char* file, int line_no, const std::string& why) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}:{}: {}", (dir / file).string(), line_no, why));
  };
  std::map<int, RigCamera> cams;
  std::istringstream cs(cam_text);
  std::string line;
  int no = 0;
  while (std::getline(cs, line)) {
    ++no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    int id = 0, w = 0, h = 0;
    std::string model;
    ls >> id >> model >> w >> h;
    std::vector<double> p;
    for (double v; ls >> v;) p.push_back(v);
    if (w <= 0 || h <= 0) return corrupt("cameras.txt", no, "bad camera line");
    auto c = ParseCamera(model, w, h, p);
    if (!c.ok()) return corrupt("cameras.txt", no, c.error().message);
    cams[id] = *c;
  }
  std::istringstream is(img_text);
  no = 0;
  while (std::getline(is, line)) {
    ++no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    SparseImage im;
    int cam_id = 0;
    double qw, qx, qy, qz, tx, ty, tz;
    ls >> im.id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> cam_id >> im.name;
    if (!ls || !cams.count(cam_id)) return corrupt("images.txt", no, "bad image line");
    im.camera = cams[cam_id];
    im.camera_id = cam_id;
    im.camera.R = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    im.camera.t = {tx, ty, tz};
    std::string pts;
    std::getline(is, pts);
    ++no;
    std::istringstream ps(pts);
    double x, y;
    int64_t pid;
    while (ps >> x >> y >> pid) {
      im.points2d.emplace_back(x, y);
      im.point3d_ids.push_back(pid);
    }
    m.images.push_back(std::move(im));
  }
  std::istringstream ps(pts_text);
  no = 0;
  while (std::getline(ps, line)) {
    ++no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    int64_t id;
    double x, y, z;
    ls >> id >> x >> y >> z;
    if (!ls) return corrupt("points3D.txt", no, "bad point line");
    m.points[id] = {x, y, z};
  }
  return m;
}

}  // namespace facerig::recon
