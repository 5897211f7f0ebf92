#include "recon/landmarks/landmark_file.h"

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>

#include "common/fs/atomic_file.h"

namespace facerig::recon {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
Error Bad(const fs::path& p, const std::string& why) {
  return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: {}", p.string(), why));
}

Result<LandmarkSet> ReadJson(const fs::path& p, const std::string& text, LengthUnit unit) {
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) return Bad(p, "not valid JSON");
  if (!j.is_object() || !j.contains("landmarks") || !j["landmarks"].is_array()) {
    return Bad(p, "expected an object with a \"landmarks\" array");
  }
  double scale = MillimetresPer(unit);
  if (j.contains("unit")) {
    std::string u = j["unit"].is_string() ? j["unit"].get<std::string>() : "";
    if (u == "mm") scale = 1;
    else if (u == "cm") scale = 10;
    else if (u == "m") scale = 1000;
    else return Bad(p, "\"unit\" must be \"mm\", \"cm\" or \"m\"");
  }
  const json& a = j["landmarks"];
  if (a.size() != kNumLandmarks) return Bad(p, fmt::format("expected {} landmarks, found {}", kNumLandmarks, a.size()));
  Eigen::MatrixXd L = Eigen::MatrixXd::Constant(kNumLandmarks, 3, std::nan(""));
  for (int i = 0; i < kNumLandmarks; ++i) {
    if (a[i].is_null()) continue;
    if (!a[i].is_array() || a[i].size() != 3) return Bad(p, fmt::format("landmark {} is not [x, y, z] or null", i));
    for (int k = 0; k < 3; ++k) {
      if (!a[i][k].is_number()) return Bad(p, fmt::format("landmark {} has a non-number coordinate", i));
      L(i, k) = a[i][k].get<double>() * scale;
    }
    if (!L.row(i).allFinite()) return Bad(p, fmt::format("landmark {} is not finite", i));
  }
  LandmarkSet set{L, Eigen::VectorXd()};
  if (j.contains("confidence")) {
    const json& c = j["confidence"];
    if (!c.is_array() || c.size() != kNumLandmarks) {
      return Bad(p, fmt::format("\"confidence\" must be an array of {} numbers in [0, 1] (or null)", kNumLandmarks));
    }
    set.confidence = Eigen::VectorXd::Zero(kNumLandmarks);
    for (int i = 0; i < kNumLandmarks; ++i) {
      if (c[i].is_null()) continue;  // a missing landmark's
      const double v = c[i].is_number() ? c[i].get<double>() : -1;
      if (!(v >= 0 && v <= 1)) return Bad(p, fmt::format("confidence {} is not a number in [0, 1]", i));
      set.confidence[i] = v;
    }
  }
  return set;
}

std::string Attr(const std::string& tag, const std::string& name) {
  std::regex re("\\b" + name + "\\s*=\\s*\"([^\"]*)\"");
  std::smatch m;
  return std::regex_search(tag, m, re) ? m[1].str() : std::string();
}

Result<Eigen::MatrixXd> ReadPickedPoints(const fs::path& p, const std::string& text, LengthUnit unit) {
  std::regex point_re("<point\\b[^>]*>");
  struct Pt {
    std::string name;
    bool active;
    Eigen::Vector3d x;
  };
  std::vector<Pt> pts;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), point_re); it != std::sregex_iterator(); ++it) {
    std::string tag = it->str();
    Pt pt;
    pt.name = Attr(tag, "name");
    pt.active = Attr(tag, "active") != "0";
    for (int k = 0; k < 3; ++k) {
      std::string v = Attr(tag, std::string(1, "xyz"[k]));
      char* end = nullptr;
      pt.x[k] = std::strtod(v.c_str(), &end);
      if (v.empty() || *end != '\0' || !std::isfinite(pt.x[k])) {
        return Bad(p, fmt::format("point {} has a bad {} coordinate", pts.size(), "xyz"[k]));
      }
    }
    pts.push_back(pt);
  }
  if (pts.empty()) return Bad(p, "no <point> elements (not a MeshLab picked-points file?)");
  // Numeric names index the landmarks (0- or 1-based); otherwise document order.
  bool numeric = true, has_zero = false;
  for (const Pt& pt : pts) {
    numeric = numeric && !pt.name.empty() && pt.name.find_first_not_of("0123456789") == std::string::npos;
    has_zero = has_zero || pt.name == "0";
  }
  Eigen::MatrixXd L = Eigen::MatrixXd::Constant(kNumLandmarks, 3, std::nan(""));
  const double scale = MillimetresPer(unit);
  for (size_t k = 0; k < pts.size(); ++k) {
    int idx = numeric ? std::stoi(pts[k].name) - (has_zero ? 0 : 1) : static_cast<int>(k);
    if (idx < 0 || idx >= kNumLandmarks) return Bad(p, fmt::format("point '{}' is not a landmark 0..67", pts[k].name));
    if (pts[k].active) L.row(idx) = (pts[k].x * scale).transpose();
  }
  return L;
}
}  // namespace

Result<LandmarkSet> ReadLandmarkSet(const fs::path& path, LengthUnit unit) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return MakeError(ErrorCode::kNotFound, fmt::format("{}: cannot open landmark file", path.string()));
  std::stringstream ss;
  ss << in.rdbuf();
  std::string ext = path.extension().string();
  if (ext == ".json") return ReadJson(path, ss.str(), unit);
  if (ext == ".pp") {
    FR_ASSIGN_OR_RETURN(Eigen::MatrixXd L, ReadPickedPoints(path, ss.str(), unit));
    return LandmarkSet{std::move(L), Eigen::VectorXd()};
  }
  return Bad(path, "unknown landmark format (.json or MeshLab .pp)");
}

Result<Eigen::MatrixXd> ReadLandmarks(const fs::path& path, LengthUnit unit) {
  FR_ASSIGN_OR_RETURN(LandmarkSet set, ReadLandmarkSet(path, unit));
  return std::move(set.mm);
}

Status WriteLandmarks(const fs::path& path, const Eigen::MatrixXd& L, const Eigen::VectorXd& confidence) {
  json a = json::array(), c = json::array();
  for (int i = 0; i < L.rows(); ++i) {
    const bool present = L.row(i).allFinite();
    if (!present)
      a.push_back(nullptr);
    else a.push_back({L(i, 0), L(i, 1), L(i, 2)});
    if (i < confidence.size()) c.push_back(present && std::isfinite(confidence[i]) ? json(confidence[i]) : json());
  }
  json j{{"unit", "mm"}, {"order", "Multi-PIE 68"}, {"landmarks", a}};
  if (confidence.size() > 0) j["confidence"] = c;
  return AtomicWriteFile(path, j.dump(1));
}

int CountPresent(const Eigen::MatrixXd& L) {
  int c = 0;
  for (int i = 0; i < L.rows(); ++i) c += L.row(i).allFinite();
  return c;
}

}  // namespace facerig::recon
