#include "recon/session/capture_stages.h"

#include <fmt/format.h>

#include <cmath>

#include "common/base/log.h"
#include "common/base/time.h"
#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "recon/dpmap/displacement.h"
#include "recon/dpmap/dpmap_io.h"
#include "recon/report/quality_report.h"
#include "recon/scan/despike.h"
#include "recon/texture/texture.h"

namespace facerig::recon {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
auto Log() { return Logger("recon"); }
using Timer = Stopwatch;
}  // namespace

json ScanInput::ToJson() const {
  return {{"unit", unit},
          {"nonmanifold_vertices_split", split_vertices},
          {"nonmanifold_faces_dropped", dropped_faces},
          {"spike_vertices_removed", spikes_removed}};
}

Result<Mesh> LoadScan(const fs::path& p, LengthUnit unit, bool strict_manifold, ScanInput* input) {
  ReadOptions ro;
  ro.unit = unit;
  ro.strict_manifold = strict_manifold;
  ReadInfo info;
  FR_ASSIGN_OR_RETURN(auto m, ReadMesh(p, ro, &info));
  Log()->info("scan {}: {} vertices, {} triangles, read as {}", p.string(), m.V.rows(), m.F.rows(),
              LengthUnitName(info.unit));
  if (input) {
    input->unit = LengthUnitName(info.unit);
    input->split_vertices = info.split_vertices;
    input->dropped_faces = info.dropped_faces;
  }
  // Spikes (stereo outliers) would read as skin detail in the displacement map: dropped here, once.
  auto clean = RemoveSpikes(std::move(m));
  if (!clean.ok()) return clean.error().WithContext(p.string());
  if (!clean->spikes.empty()) {
    Log()->info("scan {}: removed {} spike vertices ({} triangles)", p.string(), clean->spikes.size(),
                clean->triangles_removed);
  }
  if (input) input->spikes_removed = static_cast<int>(clean->spikes.size());
  return std::move(clean->mesh);
}

json FileLandmarkSource(bool oracle) { return oracle ? "oracle (simulator truth; ablation only)" : "file"; }

json ReferenceJson(const ReferenceSurface& r) {
  return {{"levels", r.levels},
          {"rms_mm", r.rms_mm},
          {"model_rms_mm", r.model_rms_mm},
          {"follow_rms_mm", r.follow_rms_mm},
          {"identity", std::vector<double>(r.identity.data(), r.identity.data() + r.identity.size())},
          {"expression", std::vector<double>(r.expression.data(), r.expression.data() + r.expression.size())},
          {"departure_mm", std::vector<double>(r.departure_mm.data(), r.departure_mm.data() + r.departure_mm.size())},
          {"meaning", "control mesh (reference.obj) of the Loop surface the displacement map is measured against"}};
}

Result<ReferenceSurface> ReadReferenceJson(const fs::path& path) {
  FR_ASSIGN_OR_RETURN(auto text, ReadFile(path));
  try {
    json j = json::parse(text);
    ReferenceSurface r;
    r.levels = j.at("levels").get<int>();
    auto id = j.at("identity").get<std::vector<double>>();
    r.identity = Eigen::Map<Eigen::VectorXd>(id.data(), static_cast<Eigen::Index>(id.size()));
    // Since stop 43: a neutral's departure from its modes (an expression's reference is fitted over
    // it); without it, an expression's model is the template's modes around `identity`.
    if (j.contains("departure_mm")) {
      auto dep = j.at("departure_mm").get<std::vector<double>>();
      r.departure_mm = Eigen::Map<Eigen::VectorXd>(dep.data(), static_cast<Eigen::Index>(dep.size()));
    }
    return r;
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}: not a reference.json ({})", path.string(), e.what()));
  }
}

Result<Registered> RegisterToFolder(const Template& tmpl, const Mesh& scan, const Eigen::MatrixXd& lms,
                                    const Eigen::VectorXd& confidence, const json& landmark_source,
                                    const ScanInput& scan_input, const std::map<std::string, double>* weights,
                                    const Mesh* neutral_tu, const ReferenceSurface* neutral_reference,
                                    const RegisterOptions& ro, const ReferenceOptions& reference,
                                    const std::string& name, const fs::path& out, const SurfaceIndex* scan_index) {
  Timer t;
  std::optional<SurfaceIndex> own;
  if (!scan_index) own.emplace(scan.V, scan.F);
  const SurfaceIndex& index = scan_index ? *scan_index : *own;
  Result<Registration> reg = MakeError(ErrorCode::kInternal, "unset");
  if (weights) {
    FR_ASSIGN_OR_RETURN(auto start, MakeExpressionStart(tmpl, neutral_tu->V, *weights));
    reg = RegisterScan(tmpl, index, lms, confidence, ro, &start);
  } else {
    reg = RegisterScan(tmpl, index, lms, confidence, ro);
  }
  if (!reg.ok()) return reg.error().WithContext(name);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) return MakeError(ErrorCode::kIo, fmt::format("{}: {}", out.string(), ec.message()));
  FR_RETURN_IF_ERROR(WriteMesh(out / "tu.obj", reg->tu));
  Registered result{reg->tu, std::nullopt};
  ReferenceOptions rfo = reference;
  rfo.identity_modes = ro.model.modes;
  auto ref = FitReferenceSurface(tmpl, index, reg->tu, weights, neutral_reference, rfo);
  json ref_json;
  if (ref.ok()) {
    FR_RETURN_IF_ERROR(WriteMesh(out / "reference.obj", ref->control));
    ref_json = ReferenceJson(*ref);
    FR_RETURN_IF_ERROR(AtomicWriteFile(out / "reference.json", ref_json.dump(1)));
    ref_json.erase("identity");
    ref_json.erase("expression");
    ref_json.erase("departure_mm");
    Log()->info("{}: reference surface: fit rms {:.4f} mm", name, ref->rms_mm);
    result.reference = std::move(*ref);
  } else {
    Log()->warn("{}: no reference surface ({}); the displacement map will use the TU mesh", name,
                ref.error().ToString());
    ref_json = {{"error", ref.error().ToString()}};
  }
  QualityReport rep = MakeQualityReport(name, tmpl, *reg, lms, {});
  rep.json["landmark_source"] = landmark_source;
  rep.json["landmark_trust"] = LandmarkSourceName(ro.landmark_source);
  rep.json["scan_input"] = scan_input.ToJson();
  rep.json["reference"] = ref_json;
  rep.json["seconds"] = t.s();
  rep.json["seconds_by_stage"] = {{"landmarks", reg->seconds.landmarks},
                                  {"rigid", reg->seconds.rigid},
                                  {"model", reg->seconds.model},
                                  {"nicp", reg->seconds.nicp},
                                  {"nicp_closest_points", reg->nicp.seconds_closest},
                                  {"nicp_setup", reg->nicp.seconds_setup},
                                  {"nicp_solves", reg->nicp.seconds_solve},
                                  {"nicp_solves_assembly", reg->nicp.seconds_assemble},
                                  {"nicp_solves_cg", reg->nicp.seconds_cg},
                                  {"nicp_solves_factorisations", reg->nicp.seconds_factor}};
  FR_RETURN_IF_ERROR(WriteQualityReport(out / "report", rep, tmpl, *reg, {}, &index));
  Log()->info("{}: registered in {:.1f} s; coverage {:.3f}, mean residual {:.3f} mm, {}", name, t.s(),
              rep.json["coverage"].get<double>(), rep.json["residual"]["mean_mm"].get<double>(),
              rep.ok() ? "pass" : "FLAGS: " + fmt::format("{}", fmt::join(rep.flags, ",")));
  return result;
}

Status DisplacementToFiles(const Mesh& tu, const SurfaceIndex& scan, const Mesh* reference, int size, double scale_mm,
                           int threads, const fs::path& stem) {
  Timer t;
  DpmapOptions o;
  o.size = size;
  o.smooth.scale_mm = scale_mm;
  o.threads = threads;
  FR_ASSIGN_OR_RETURN(auto map, ComputeDisplacement(tu, scan, o, reference));
  FR_RETURN_IF_ERROR(WriteDisplacementMap(stem, map));
  Log()->info(
      "displacement map {}^2 over {} in {:.1f} s: valid {:.3f}, filled {:.4f}, range [{:.3f}, {:.3f}] mm -> {}.png",
      size, reference ? "the reference surface" : "the TU mesh", t.s(), map.valid_fraction, map.filled_fraction,
      map.min_mm, map.max_mm, stem.string());
  return OkStatus();
}

Result<std::vector<Photo>> LoadPhotosLogged(const std::vector<RigCamera>& cams, const std::vector<fs::path>& files,
                                            const std::vector<std::string>& serials) {
  std::vector<std::string> skipped;
  auto photos = LoadPhotos(cams, files, serials, &skipped);
  for (const auto& s : skipped) Log()->warn("photo skipped: {}", s);
  if (!photos.ok()) return photos.error().WithContext("photos");
  return photos;
}

namespace {
// Photos of a folder of <position>_<serial>.jpg.
Status ListPhotos(const fs::path& dir, std::vector<fs::path>* files, std::vector<std::string>* serials) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::string position, serial;
    if (!ParseImageName(e.path(), &position, &serial)) continue;
    files->push_back(e.path());
    serials->push_back(serial);
  }
  if (ec) return MakeError(ErrorCode::kNotFound, fmt::format("{}: {}", dir.string(), ec.message()));
  return OkStatus();
}

}  // namespace

Result<std::vector<Photo>> LoadFolderPhotos(const fs::path& calibration, const fs::path& dir) {
  FR_ASSIGN_OR_RETURN(auto cams, ReadParamsJson(calibration));
  std::vector<fs::path> files;
  std::vector<std::string> serials;
  FR_RETURN_IF_ERROR(ListPhotos(dir, &files, &serials));
  return LoadPhotosLogged(cams, files, serials);
}

Status TextureToFiles(const Mesh& tu, const std::vector<Photo>& photos, const Mesh* occluder, int size, int threads,
                      bool exposure_compensation, const fs::path& stem) {
  Timer t;
  TextureOptions o;
  o.size = size;
  o.threads = threads;
  o.exposure_compensation = exposure_compensation;
  FR_ASSIGN_OR_RETURN(auto tex, ComputeTexture(tu, photos, o, occluder));
  FR_RETURN_IF_ERROR(WriteTexture(stem, tex));
  // The gains divided out, per camera (the body's exposure and white balance against the rig's mean).
  json cams = json::object();
  double lo = 1e9, hi = -1e9;
  int own = 0;
  for (size_t c = 0; c < photos.size(); ++c) {
    const Eigen::Vector3d& g = tex.camera_gain[c];
    const bool estimated = tex.gain_samples[c] >= o.min_gain_samples && exposure_compensation;
    cams[photos[c].camera.name.empty() ? std::to_string(c) : photos[c].camera.name] = {
        {"gain_rgb", {g.x(), g.y(), g.z()}}, {"texels", tex.gain_samples[c]}, {"estimated", estimated}};
    if (estimated) {
      ++own;
      lo = std::min(lo, std::log2(g.y()));
      hi = std::max(hi, std::log2(g.y()));
    }
  }
  json gj{{"exposure_compensation", exposure_compensation},
          {"meaning",
           "linear per-channel gain divided out of each photo before blending (recon/texture/texture.h); "
           "1 = not estimated (too few shared texels) or compensation off"},
          {"cameras", cams}};
  FR_RETURN_IF_ERROR(AtomicWriteFile(fs::path(stem.string() + "_gains.json"), gj.dump(1) + "\n"));
  if (exposure_compensation) {
    Logger("recon.texture")
        ->info("per-camera gains for {} of {} photos, green spread {:.2f} EV", own, photos.size(), own ? hi - lo : 0.0);
  }
  Log()->info("texture map {}^2 from {} photos in {:.1f} s: coverage {:.3f} -> {}.png", size, photos.size(), t.s(),
              tex.coverage, stem.string());
  return OkStatus();
}
Result<AutoLandmarks> AutoLandmarksOf(const std::vector<Photo>& photos, const FaceLandmarker& model,
                                      const SurfaceIndex* scan) {
  Timer t;
  auto lm = DetectLandmarks3d(photos, model, scan, AutoLandmarkOptions{});
  if (!lm.ok()) return lm.error();
  const json r = lm->Report();
  Logger("recon.landmarks")
      ->info("face in {} photos ({} without, {} dropped as inconsistent), {} of 68 triangulated, {} snapped ({:.1f} s)",
             lm->detected.size(), lm->no_face.size(), lm->dropped_views.size(), r["landmarks_present"].get<int>(),
             r["landmarks_snapped"].get<int>(), t.s());
  return lm;
}

}  // namespace facerig::recon
