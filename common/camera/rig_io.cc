#include "common/camera/rig_io.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <sstream>

#include "common/fs/atomic_file.h"

namespace facerig {
namespace fs = std::filesystem;
using nlohmann::json;

std::string ImageName(const RigCamera& c) { return fmt::format("{}_{}.jpg", c.name, c.serial); }

bool PositionChosen(const std::string& position, const std::vector<std::string>& prefixes) {
  if (prefixes.empty()) return true;
  for (const auto& p : prefixes) {
    if (position.rfind(p, 0) == 0) return true;
  }
  return false;
}

bool ParseImageName(const std::filesystem::path& file, std::string* position, std::string* serial) {
  if (file.extension() != ".jpg") return false;
  const std::string stem = file.stem().string();
  const size_t us = stem.find('_');
  if (us == std::string::npos || us == 0 || us + 1 == stem.size()) return false;
  *position = stem.substr(0, us);
  *serial = stem.substr(us + 1);
  return true;
}

Status WriteParamsJson(const fs::path& file, const std::vector<RigCamera>& cams) {
  json j = json::object();
  for (const RigCamera& c : cams) {
    std::string v = std::to_string(c.index);
    j[v + "_K"] = {{c.fx, 0.0, c.cx - 0.5, 0.0}, {0.0, c.fy, c.cy - 0.5, 0.0}, {0.0, 0.0, 1.0, 0.0}, {0.0, 0.0, 0.0, 1.0}};
    json rt = json::array();
    for (int r = 0; r < 3; ++r) rt.push_back({c.R(r, 0), c.R(r, 1), c.R(r, 2), c.t[r]});
    j[v + "_Rt"] = rt;
    j[v + "_distortion"] = {c.k1, c.k2, c.p1, c.p2, c.k3};
    j[v + "_width"] = c.width;
    j[v + "_height"] = c.height;
    j[v + "_valid"] = true;
    j[v + "_sn"] = c.serial;
    j[v + "_name"] = c.name;
  }
  return AtomicWriteFile(file, j.dump(1) + "\n");
}

Result<std::vector<RigCamera>> ReadParamsJson(const fs::path& file) {
  FR_ASSIGN_OR_RETURN(std::string text, ReadFile(file));
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return MakeError(ErrorCode::kCorrupt, file.string() + ": not a JSON object");
  std::vector<RigCamera> out;
  try {
    for (int i = 0; j.contains(std::to_string(i) + "_K"); ++i) {
      std::string v = std::to_string(i);
      RigCamera c;
      c.index = i;
      const json& K = j[v + "_K"];
      c.fx = K[0][0];
      c.fy = K[1][1];
      c.cx = K[0][2].get<double>() + 0.5;
      c.cy = K[1][2].get<double>() + 0.5;
      const json& rt = j[v + "_Rt"];
      for (int r = 0; r < 3; ++r) {
        for (int k = 0; k < 3; ++k) c.R(r, k) = rt[r][k];
        c.t[r] = rt[r][3];
      }
      const json& d = j[v + "_distortion"];
      c.k1 = d[0];
      c.k2 = d[1];
      c.p1 = d[2];
      c.p2 = d[3];
      c.k3 = d[4];
      c.width = j[v + "_width"];
      c.height = j[v + "_height"];
      c.serial = j.value(v + "_sn", "");
      c.name = j.value(v + "_name", v);
      out.push_back(c);
    }
  } catch (const json::exception& e) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("{}: {}", file.string(), e.what()));
  }
  return out;
}

Status WriteColmapModel(const fs::path& dir, const std::vector<RigCamera>& cams) {
  std::string cameras = "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  std::string images = "# Image list with two lines of data per image:\n"
                       "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  for (const RigCamera& c : cams) {
    cameras += fmt::format("{} FULL_OPENCV {} {} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} 0 0 0\n",
                           c.index + 1, c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.k1, c.k2, c.p1, c.p2, c.k3);
    Eigen::Quaterniond q(c.R);
    q.normalize();
    if (q.w() < 0) q.coeffs() *= -1;
    images += fmt::format("{} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {} {}\n\n", c.index + 1, q.w(), q.x(),
                          q.y(), q.z(), c.t.x(), c.t.y(), c.t.z(), c.index + 1, ImageName(c));
  }
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "cameras.txt", cameras));
  FR_RETURN_IF_ERROR(AtomicWriteFile(dir / "images.txt", images));
  return AtomicWriteFile(dir / "points3D.txt", "# 3D point list (empty: calibration only)\n");
}

Result<std::vector<RigCamera>> ReadColmapModel(const fs::path& dir) {
  FR_ASSIGN_OR_RETURN(std::string cam_text, ReadFile(dir / "cameras.txt"));
  FR_ASSIGN_OR_RETURN(std::string img_text, ReadFile(dir / "images.txt"));
  std::map<int, RigCamera> by_id;
  std::istringstream cs(cam_text);
  std::string line;
  while (std::getline(cs, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    int id;
    std::string model;
    RigCamera c;
    double k4, k5, k6;
    ls >> id >> model >> c.width >> c.height >> c.fx >> c.fy >> c.cx >> c.cy >> c.k1 >> c.k2 >> c.p1 >> c.p2 >> c.k3 >> k4 >> k5 >> k6;
    if (!ls || model != "FULL_OPENCV") return MakeError(ErrorCode::kCorrupt, "cameras.txt: bad line: " + line);
    c.index = id - 1;
    by_id[id] = c;
  }
  std::istringstream is(img_text);
  std::vector<RigCamera> out;
  while (std::getline(is, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    int id, cam_id;
    double qw, qx, qy, qz, tx, ty, tz;
    std::string name;
    ls >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> cam_id >> name;
    if (!ls || !by_id.count(cam_id)) return MakeError(ErrorCode::kCorrupt, "images.txt: bad line: " + line);
    RigCamera c = by_id[cam_id];
    c.R = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    c.t = {tx, ty, tz};
    auto us = name.find('_');
    c.name = name.substr(0, us);
    c.serial = name.substr(us + 1, name.find('.') - us - 1);
    out.push_back(c);
    std::getline(is, line);  // the POINTS2D line
  }
  return out;
}

}  // namespace facerig
