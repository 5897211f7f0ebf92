#include "recon/app/commands.h"

#include <fmt/format.h>

#include <chrono>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "common/base/log.h"
#include "common/base/time.h"
#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "common/image/image_io.h"
#include "common/protocol/expression_protocol.h"
#include "common/session/layout.h"
#include "common/session/store.h"
#include "recon/app/calibrate_command.h"
#include "recon/app/model_commands.h"
#include "recon/detect/landmark_trainer.h"
#include "recon/dpmap/displacement.h"
#include "recon/dpmap/dpmap_io.h"
#include "recon/dpmap/rebuild.h"
#include "recon/eval/session_truth.h"
#include "recon/eval/truth_error.h"
#include "recon/landmarks/landmark_file.h"
#include "recon/register/reference_surface.h"
#include "recon/register/register.h"
#include "recon/report/quality_report.h"
#include "recon/scan/despike.h"
#include "recon/texture/texture.h"
#include "recon/triangulate/auto_landmarks.h"

namespace facerig::recon {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
auto Log() { return Logger("recon"); }

using Timer = Stopwatch;

// What reading a scan did to it, for the report.
struct ScanInput {
  std::string unit;
  int split_vertices = 0, dropped_faces = 0, spikes_removed = 0;
  nlohmann::json ToJson() const {
    return {{"unit", unit}, {"nonmanifold_vertices_split", split_vertices},
            {"nonmanifold_faces_dropped", dropped_faces}, {"spike_vertices_removed", spikes_removed}};
  }
};

Result<Mesh> LoadScan(const fs::path& p, LengthUnit unit, bool strict_manifold = false, ScanInput* input = nullptr) {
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

Result<Template> LoadTmpl(const CommonArgs& c, bool identities) {
  TemplateOptions to;
  to.ict_dir = c.ict_dir;
  to.identities = identities ? 100 : 0;
  return LoadTemplate(to);
}

fs::path ExpressionsFile(const CommonArgs& c) {
  if (!c.expressions_file.empty()) return c.expressions_file;
  return fs::path(FACERIG_CONFIG_DIR) / "expressions.json";
}

Result<std::map<std::string, double>> ExpressionWeights(const CommonArgs& c, const Template& t, const std::string& name) {
  FR_ASSIGN_OR_RETURN(auto defs, LoadExpressions(ExpressionsFile(c), t.model->expression_names));
  const ExpressionDef* d = FindExpression(defs, name);
  if (!d) return MakeError(ErrorCode::kInvalidArgument, fmt::format("unknown expression '{}' (see {})", name, ExpressionsFile(c).string()));
  return d->weights;
}

json FileLandmarkSource(bool oracle) { return oracle ? "oracle (simulator truth; ablation only)" : "file"; }

json ReferenceJson(const ReferenceSurface& r) {
  return {{"levels", r.levels}, {"rms_mm", r.rms_mm},
          {"identity", std::vector<double>(r.identity.data(), r.identity.data() + r.identity.size())},
          {"expression", std::vector<double>(r.expression.data(), r.expression.data() + r.expression.size())},
          {"meaning", "control mesh (reference.obj) of the Loop surface the displacement map is measured against"}};
}

// The identity coefficients of a reference.json (the prior of an expression's reference).
Result<ReferenceSurface> ReadReferenceJson(const fs::path& path) {
  FR_ASSIGN_OR_RETURN(auto text, ReadFile(path));
  try {
    json j = json::parse(text);
    ReferenceSurface r;
    r.levels = j.at("levels").get<int>();
    auto id = j.at("identity").get<std::vector<double>>();
    r.identity = Eigen::Map<Eigen::VectorXd>(id.data(), static_cast<Eigen::Index>(id.size()));
    return r;
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: not a reference.json ({})", path.string(), e.what()));
  }
}

struct Registered {
  Mesh tu;
  std::optional<ReferenceSurface> reference;  // empty if its fit failed (the map then uses the TU mesh)
};

// Registers one scan and fits its reference surface; writes tu.obj, reference.obj/.json and the
// report into `out`.
// `landmark_source` goes into the report as is (a string, or the automatic landmarks' report), and so
// does `scan_input` (what reading the scan did to it).
Result<Registered> RegisterOne(const Template& tmpl, const Mesh& scan, const Eigen::MatrixXd& lms,
                               const Eigen::VectorXd& confidence, const json& landmark_source,
                               const ScanInput& scan_input, const std::map<std::string, double>* weights,
                               const Mesh* neutral_tu, const ReferenceSurface* neutral_reference,
                               const RegisterOptions& ro, const std::string& name, const fs::path& out,
                               const SurfaceIndex* scan_index = nullptr) {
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
  ReferenceOptions rfo;
  rfo.identity_modes = ro.model.modes;
  auto ref = FitReferenceSurface(tmpl, index, reg->tu, weights, neutral_reference, rfo);
  json ref_json;
  if (ref.ok()) {
    FR_RETURN_IF_ERROR(WriteMesh(out / "reference.obj", ref->control));
    ref_json = ReferenceJson(*ref);
    FR_RETURN_IF_ERROR(AtomicWriteFile(out / "reference.json", ref_json.dump(1)));
    ref_json.erase("identity");
    ref_json.erase("expression");
    Log()->info("{}: reference surface: fit rms {:.4f} mm", name, ref->rms_mm);
    result.reference = std::move(*ref);
  } else {
    Log()->warn("{}: no reference surface ({}); the displacement map will use the TU mesh", name, ref.error().ToString());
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

Status DpmapOne(const Mesh& tu, const SurfaceIndex& scan, const Mesh* reference, int size, double scale_mm, int threads,
                const fs::path& stem) {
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

// The photos of a folder of <position>_<serial>.jpg with the cameras of a params.json.
Result<std::vector<Photo>> LoadFolderPhotos(const fs::path& calibration, const fs::path& dir) {
  FR_ASSIGN_OR_RETURN(auto cams, ReadParamsJson(calibration));
  std::vector<fs::path> files;
  std::vector<std::string> serials;
  FR_RETURN_IF_ERROR(ListPhotos(dir, &files, &serials));
  return LoadPhotosLogged(cams, files, serials);
}

Status TextureOne(const Mesh& tu, const std::vector<Photo>& photos, const Mesh* occluder, int size, int threads,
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
          {"meaning", "linear per-channel gain divided out of each photo before blending (recon/texture/texture.h); "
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
}  // namespace

Status RunRegister(const RegisterArgs& a) {
  if (a.out.empty()) return MakeError(ErrorCode::kInvalidArgument, "register: --out is required");
  if (a.landmarks.empty()) return MakeError(ErrorCode::kInvalidArgument, "register: --landmarks (or --oracle-landmarks) is required");
  const bool expr = a.expression != "neutral";
  if (expr && a.neutral_tu.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, "register: an expression needs the subject's --neutral-tu");
  }
  ScanInput input;
  auto scan = LoadScan(a.scan, a.unit, a.common.strict_manifold, &input);
  if (!scan.ok()) return scan.error();
  FR_ASSIGN_OR_RETURN(auto lmset, ReadLandmarkSet(a.landmarks));
  const Eigen::MatrixXd& lms = lmset.mm;
  FR_ASSIGN_OR_RETURN(auto tmpl, LoadTmpl(a.common, !expr));
  RegisterOptions ro;
  ro.landmark_source = a.landmark_source;
  ro.model.modes = a.model_modes;
  ro.expression_basis = a.expression_basis;
  if (!expr) {
    auto tu = RegisterOne(tmpl, *scan, lms, lmset.confidence, FileLandmarkSource(a.landmarks_are_oracle), input,
                          nullptr, nullptr, nullptr, ro, a.scan.filename().string(), a.out);
    return tu.ok() ? OkStatus() : Status(tu.error());
  }
  FR_ASSIGN_OR_RETURN(auto w, ExpressionWeights(a.common, tmpl, a.expression));
  FR_ASSIGN_OR_RETURN(auto ntu, ReadMesh(a.neutral_tu, {}));
  if (ntu.V.rows() != tmpl.num_vertices()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}: not a TU mesh ({} vertices, the template has {})", a.neutral_tu.string(),
                                 ntu.V.rows(), tmpl.num_vertices()));
  }
  std::optional<ReferenceSurface> nref;
  if (!a.neutral_reference.empty()) {
    FR_ASSIGN_OR_RETURN(auto r, ReadReferenceJson(a.neutral_reference));
    nref = std::move(r);
  }
  ro.expression_mobile_landmarks = a.expression_landmarks != "stable";
  auto tu = RegisterOne(tmpl, *scan, lms, lmset.confidence, FileLandmarkSource(a.landmarks_are_oracle), input, &w, &ntu,
                        nref ? &*nref : nullptr, ro, a.scan.filename().string(), a.out);
  return tu.ok() ? OkStatus() : Status(tu.error());
}

Status RunDpmap(const DpmapArgs& a) {
  auto tu = ReadMesh(a.tu, {});
  if (!tu.ok()) return tu.error();
  if (!tu->has_uv()) return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: no UVs (not a TU mesh?)", a.tu.string()));
  std::optional<Mesh> reference;
  if (!a.reference.empty()) {
    FR_ASSIGN_OR_RETURN(auto r, ReadMesh(a.reference, {}));
    if (r.V.rows() != tu->V.rows()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("{}: {} vertices, the TU mesh has {} (not its reference?)", a.reference.string(),
                                   r.V.rows(), tu->V.rows()));
    }
    reference = std::move(r);
  }
  FR_ASSIGN_OR_RETURN(auto scan, LoadScan(a.scan, a.unit));
  const SurfaceIndex index(scan.V, scan.F);
  return DpmapOne(*tu, index, reference ? &*reference : nullptr, a.size, a.scale_mm, a.threads, a.out);
}

Status RunRebuild(const RebuildArgs& a) {
  FR_ASSIGN_OR_RETURN(auto tu, ReadMesh(a.tu, {}));
  FR_ASSIGN_OR_RETURN(auto map, ReadDisplacementMap(a.dpmap));
  FR_ASSIGN_OR_RETURN(auto m, RebuildDetailed(tu, map, a.levels));
  FR_RETURN_IF_ERROR(WriteMesh(a.out, m));
  Log()->info("rebuilt {} vertices, {} triangles -> {}", m.V.rows(), m.F.rows(), a.out.string());
  return OkStatus();
}

Status RunTexture(const TextureArgs& a) {
  FR_ASSIGN_OR_RETURN(auto tu, ReadMesh(a.tu, {}));
  FR_ASSIGN_OR_RETURN(auto photos, LoadFolderPhotos(a.calibration, a.photos));
  std::optional<Mesh> occ;
  if (!a.scan.empty()) {
    FR_ASSIGN_OR_RETURN(auto s, LoadScan(a.scan, LengthUnit::kAuto));
    occ = std::move(s);
  }
  return TextureOne(tu, photos, occ ? &*occ : nullptr, a.size, a.threads, a.exposure_compensation, a.out);
}

Status RunTrainLandmarks(const TrainLandmarksArgs& a) {
  if (a.renders.empty()) return MakeError(ErrorCode::kInvalidArgument, "train-landmarks: give --renders DIR...");
  if (a.out.empty()) return MakeError(ErrorCode::kInvalidArgument, "train-landmarks: --out is required");
  Timer t;
  std::vector<LandmarkSample> samples;
  for (const auto& d : a.renders) {
    FR_ASSIGN_OR_RETURN(auto v, ReadRenderedViews(d, a.views));
    for (auto& s : v) samples.push_back(std::move(s));
  }
  Logger("recon.landmarks")
      ->info("training: {} views from {} renders read in {:.1f} s", samples.size(), a.renders.size(), t.s());
  LandmarkTrainOptions o;
  o.cascade_depth = a.cascade_depth;
  o.tree_depth = a.tree_depth;
  o.trees_per_level = a.trees_per_level;
  o.oversampling = a.oversampling;
  o.held_out_fraction = a.held_out_fraction;
  o.threads = a.threads;
  FR_ASSIGN_OR_RETURN(auto rep, TrainLandmarkModel(samples, o, a.out));
  auto errors = [](const LandmarkErrors& e) {
    return json{{"faces", e.faces}, {"mean_px", e.mean_px}, {"p95_px", e.p95_px}, {"mean_interocular", e.mean_iod}};
  };
  std::vector<std::string> dirs;
  for (const auto& d : a.renders) dirs.push_back(d.string());
  json j{{"model", a.out.filename().string()},
         {"renders", dirs},
         {"views", a.views},
         {"samples", rep.samples},
         {"no_face", rep.no_face},
         {"held_out_subjects", rep.held_out_groups},
         {"train", errors(rep.train)},
         {"held_out", errors(rep.held_out)},
         {"options",
          {{"cascade_depth", o.cascade_depth},
           {"tree_depth", o.tree_depth},
           {"trees_per_level", o.trees_per_level},
           {"oversampling", o.oversampling},
           {"nu", o.nu}}},
         {"seconds", rep.seconds}};
  fs::path report = fs::path(a.out).replace_extension(".json");
  FR_RETURN_IF_ERROR(AtomicWriteFile(report, j.dump(1)));
  Logger("recon.landmarks")
      ->info(
          "training: {} faces ({} without a detected face) in {:.0f} s; error train {:.2f} px, held-out {:.2f} px "
          "({:.2f} % of the inter-ocular distance, {} faces) -> {}",
          rep.train.faces, rep.no_face, rep.seconds, rep.train.mean_px, rep.held_out.mean_px,
          100 * rep.held_out.mean_iod, rep.held_out.faces, a.out.string());
  return OkStatus();
}

namespace {
// `scan` (optional) is the index of the scan the points are snapped to.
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
}  // namespace

Status RunLandmarks(const LandmarksArgs& a) {
  if (a.out.empty()) return MakeError(ErrorCode::kInvalidArgument, "landmarks: --out is required");
  FR_ASSIGN_OR_RETURN(auto model, FaceLandmarker::Load(a.model));
  FR_ASSIGN_OR_RETURN(auto photos, LoadFolderPhotos(a.calibration, a.photos));
  std::optional<SurfaceIndex> scan;
  if (!a.scan.empty()) {
    FR_ASSIGN_OR_RETURN(auto m, LoadScan(a.scan, a.unit));
    scan.emplace(m.V, m.F);
  }
  FR_ASSIGN_OR_RETURN(auto lm, AutoLandmarksOf(photos, model, scan ? &*scan : nullptr));
  FR_RETURN_IF_ERROR(WriteLandmarks(a.out, lm.landmarks, lm.confidence));
  fs::path report = a.out.parent_path() / (a.out.stem().string() + "_report.json");
  return AtomicWriteFile(report, lm.Report().dump(1));
}

fs::path ExpressionsFileOf(const CommonArgs& c) { return ExpressionsFile(c); }

Status RunMvsCommand(const MvsArgs& a) {
  if (a.out.empty()) return MakeError(ErrorCode::kInvalidArgument, "mvs: --out is required");
  FR_RETURN_IF_ERROR(a.mvs.Check());
  FR_ASSIGN_OR_RETURN(auto photos, LoadFolderPhotos(a.calibration, a.photos));
  fs::path ws = a.workspace.empty() ? a.out.parent_path() / (a.out.stem().string() + "_mvs") : a.workspace;
  Timer t;
  Mesh scan;
  auto rep = RunMvs(photos, ws, a.mvs, &scan, [&](const std::string& stage, int d, int n) {
    if (stage != "depth")
      Logger("recon.mvs")->info("{}", stage);
    else if (d % 5 == 0 || d == n)
      Logger("recon.mvs")->info("depth maps {}/{} ({:.0f} s)", d, n, t.s());
  });
  if (!rep.ok()) return rep.error();
  FR_RETURN_IF_ERROR(WriteMesh(a.out, scan));
  Logger("recon.mvs")
      ->info("{} views {}x{} -> {} fused points -> scan {} vertices, {} faces in {:.0f} s ({}; workspace {})",
             rep->views.size(), rep->width, rep->height, rep->fused_points, rep->scan_vertices, rep->scan_faces, t.s(),
             a.out.string(), ws.string());
  return OkStatus();
}

Status RunSession(const SessionArgs& a) {
  if (a.out.empty()) return MakeError(ErrorCode::kInvalidArgument, "session: --out is required");
  if (!a.scans.empty() && a.scans_from_sim_truth)
    return MakeError(ErrorCode::kInvalidArgument, "session: --scans and --scans-from-sim-truth exclude each other");
  const bool from_photos = a.scans.empty() && !a.scans_from_sim_truth;  // multi-view stereo (default)
  if (from_photos) {
    FR_RETURN_IF_ERROR(a.mvs.Check());
  }
  if (!a.calibration.empty() && a.calibration_from_sim_truth) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "session: --calibration and --calibration-from-sim-truth exclude each other (default: the rig "
                     "calibration recon calibrate made before the session)");
  }
  FR_ASSIGN_OR_RETURN(auto store, session::Store::OpenReadOnly(a.db));
  int64_t sid = a.session;
  if (sid == 0) {  // the newest: session ids are dense from 1
    while (store->GetSession(sid + 1).ok()) ++sid;
    if (sid == 0) return MakeError(ErrorCode::kNotFound, fmt::format("{}: no sessions", a.db.string()));
  }
  auto session = store->GetSession(sid);
  if (!session.ok()) return session.error().WithContext("session");
  FR_ASSIGN_OR_RETURN(auto caps, store->CapturesOfSession(sid));
  // The cameras: --calibration, the ablation, or (default) the rig calibration from before the session.
  fs::path calibration = a.calibration;
  json calibration_source = a.calibration.string();
  if (a.calibration_from_sim_truth) {
    calibration_source = "simulator truth (params.json)";
  } else if (a.calibration.empty()) {
    int64_t first = caps.empty() ? 0 : caps.front().id;
    for (const auto& c : caps) first = std::min(first, c.id);
    auto cal = FindSessionCalibration(*store, first);
    if (!cal.ok()) return cal.error().WithContext(fmt::format("session {}", session->name));
    calibration = cal->params;
    calibration_source = {{"rig_calibration", cal->id}, {"params", cal->params.string()},
                          {"median_reproj_px", cal->median_reproj_px}, {"moved", cal->moved}};
    Log()->info("session {}: cameras from rig calibration {} ({}; median reprojection {:.3f} px{})", session->name,
                cal->id, cal->params.string(), cal->median_reproj_px,
                cal->moved.empty() ? "" : "; cameras found moved: " + cal->moved);
  }
  // The latest take per expression.
  std::map<std::string, session::CaptureRow> latest;
  for (const auto& c : caps) {
    if (c.kind != "subject" || c.status == session::CaptureStatus::kFailed ||
        c.status == session::CaptureStatus::kFiring)
      continue;
    auto it = latest.find(c.expression);
    if (it == latest.end() || c.take > it->second.take) latest[c.expression] = c;
  }
  if (!latest.count("neutral")) return MakeError(ErrorCode::kFailedPrecondition, fmt::format("session {}: no neutral capture", session->name));
  if (a.oracle_landmarks && !a.landmark_model.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, "session: --landmark-model and --oracle-landmarks exclude each other");
  }
  if (!a.oracle_landmarks && a.landmark_model.empty() && a.scans.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "session: landmarks come from --landmark-model (automatic), --scans DIR (<expression>.json) "
                     "or --oracle-landmarks (ablation)");
  }
  std::optional<FaceLandmarker> model;
  if (!a.landmark_model.empty()) {
    FR_ASSIGN_OR_RETURN(auto m, FaceLandmarker::Load(a.landmark_model));
    model = std::move(m);
  }
  FR_ASSIGN_OR_RETURN(auto tmpl, LoadTmpl(a.common, true));
  std::vector<std::string> order{"neutral"};
  for (const auto& [name, c] : latest) {
    if (name != "neutral") order.push_back(name);
  }
  json summary = json::array();
  std::optional<Mesh> neutral_tu;
  std::optional<ReferenceSurface> neutral_reference;
  Timer total;
  int done = 0, failed = 0;
  for (size_t k = 0; k < order.size(); ++k) {
    const std::string& name = order[k];
    const session::CaptureRow& c = latest[name];
    Log()->info("[{}/{}] {} (capture {}, take {})", k + 1, order.size(), name, c.id, c.take);
    fs::path folder(c.folder), out = a.out / name;
    fs::path scan_path = a.scans_from_sim_truth ? session::Layout::TruthDir(folder) / "mesh_dense.ply"
                         : from_photos          ? out / "scan.ply"
                                                : a.scans / (name + ".ply");
    auto fail = [&](const Error& e) {
      Log()->error("{}: {}", name, e.ToString());
      summary.push_back({{"expression", name}, {"capture", c.id}, {"error", e.ToString()}});
      ++failed;
    };
    // Photos of this capture, matched to the calibration by serial.
    fs::path calib = a.calibration_from_sim_truth ? session::Layout::TruthDir(folder) / "params.json" : calibration;
    auto cams = ReadParamsJson(calib);
    auto images = store->ImagesOf(c.id);
    if (!cams.ok() || !images.ok()) {
      fail(!cams.ok() ? cams.error() : images.error());
      if (name == "neutral") break;
      continue;
    }
    std::vector<fs::path> files;
    std::vector<std::string> serials;
    for (const auto& im : *images) {
      if (im.state != session::ImageState::kVerified || im.path.empty()) continue;
      files.push_back(im.path);
      serials.push_back(im.serial);
    }
    auto photos = LoadPhotosLogged(*cams, files, serials);
    if (!photos.ok()) { fail(photos.error()); if (name == "neutral") break; continue; }
    // The scan: multi-view stereo of the photos (default), a file, or the simulator's truth (ablation).
    if (from_photos) {
      Timer tm;
      Mesh mvs_scan;
      MvsOptions mo = a.mvs;
      if (a.common.threads > 0 && mo.threads == 0) mo.threads = a.common.threads;  // session --threads
      auto rep = RunMvs(*photos, out / "mvs", mo, &mvs_scan, [&](const std::string& stage, int d, int n) {
        if (stage == "depth" && (d % 10 == 0 || d == n)) Log()->info("{}: mvs depth maps {}/{}", name, d, n);
      });
      Status ws = rep.ok() ? WriteMesh(scan_path, mvs_scan) : Status(rep.error());
      if (!ws.ok()) { fail(ws.error().WithContext("mvs")); if (name == "neutral") break; continue; }
      Log()->info("{}: mvs scan {} vertices from {} fused points in {:.0f} s", name, rep->scan_vertices,
                  rep->fused_points, tm.s());
    }
    ScanInput scan_input;
    auto scan = LoadScan(scan_path, from_photos ? LengthUnit::kMillimetre : LengthUnit::kAuto, a.common.strict_manifold,
                         &scan_input);
    if (!scan.ok()) { fail(scan.error()); if (name == "neutral") break; continue; }
    const SurfaceIndex scan_index(scan->V, scan->F);  // one BVH for the landmark snap and registration
    // Landmarks: automatic from the photos, the oracle, or a file.
    Result<Eigen::MatrixXd> lms = MakeError(ErrorCode::kInternal, "unset");
    Eigen::VectorXd lm_confidence;  // empty: every landmark 1
    json lm_source;
    if (model) {
      auto auto_lm = AutoLandmarksOf(*photos, *model, &scan_index);
      if (auto_lm.ok()) {
        lms = auto_lm->landmarks;
        lm_confidence = auto_lm->confidence;
        lm_source = auto_lm->Report();
        if (Status s = WriteLandmarks(out / "landmarks.json", auto_lm->landmarks, auto_lm->confidence); !s.ok()) {
          lms = s.error();
        }
      } else {
        lms = auto_lm.error();
      }
    } else {
      fs::path lm_path =
          a.oracle_landmarks ? session::Layout::TruthDir(folder) / "landmarks3d.json" : a.scans / (name + ".json");
      auto set = ReadLandmarkSet(lm_path);
      if (set.ok()) {
        lms = std::move(set->mm);
        lm_confidence = std::move(set->confidence);
      } else {
        lms = set.error();
      }
      lm_source = FileLandmarkSource(a.oracle_landmarks);
    }
    if (!lms.ok()) { fail(lms.error()); if (name == "neutral") break; continue; }
    std::map<std::string, double> w;
    if (name != "neutral") {
      auto ew = ExpressionWeights(a.common, tmpl, name);
      if (!ew.ok()) { fail(ew.error()); continue; }
      w = *ew;
    }
    RegisterOptions ro;
    // Landmarks from the photos are a detector's; a file's (or the oracle's) were placed on the scan.
    ro.landmark_source = model ? LandmarkSource::kDetected : LandmarkSource::kAnnotated;
    ro.expression_mobile_landmarks = !model;  // detected landmarks: the stable ones guide expressions
    ro.expression_basis = a.expression_basis;
    auto reg = RegisterOne(tmpl, *scan, *lms, lm_confidence, lm_source, scan_input, name == "neutral" ? nullptr : &w,
                           neutral_tu ? &*neutral_tu : nullptr, neutral_reference ? &*neutral_reference : nullptr, ro,
                           name, out, &scan_index);
    if (!reg.ok()) { fail(reg.error()); if (name == "neutral") break; continue; }
    const Mesh* tu = &reg->tu;
    if (name == "neutral") {
      neutral_tu = reg->tu;
      neutral_reference = reg->reference;
    }
    if (Status s = DpmapOne(*tu, scan_index, reg->reference ? &reg->reference->control : nullptr, a.dpmap_size,
                            a.dpmap_scale_mm, a.common.threads, out / "dpmap");
        !s.ok()) {
      fail(s.error());
      continue;
    }
    if (Status s = TextureOne(*tu, *photos, &*scan, a.texture_size, a.common.threads, a.texture_exposure_compensation, out / "texture"); !s.ok()) { fail(s.error()); continue; }
    summary.push_back({{"expression", name}, {"capture", c.id}, {"take", c.take}, {"folder", out.string()},
                       {"params", calib.string()}});
    ++done;
  }
  json j{{"session", session->name}, {"subject", session->subject_code}, {"expressions", summary},
         {"done", done}, {"failed", failed}, {"seconds", total.s()},
         {"scans", a.scans_from_sim_truth ? "simulator truth (mesh_dense.ply)"
                   : from_photos         ? "multi-view stereo of the photos (recon/mvs, colmap stereo_fusion)"
                                         : a.scans.string()},
         {"calibration", calibration_source},
         {"landmarks", model ? "automatic (" + a.landmark_model.filename().string() + ")"
                            : a.oracle_landmarks ? "oracle (simulator truth)" : "files"}};
  std::error_code ec;
  fs::create_directories(a.out, ec);
  FR_RETURN_IF_ERROR(AtomicWriteFile(a.out / "session.json", j.dump(1)));
  Log()->info("session {}: {} expressions reconstructed, {} failed, {:.0f} s -> {}", session->name, done, failed,
              total.s(), a.out.string());
  if (failed > 0) return MakeError(ErrorCode::kFailedPrecondition, fmt::format("session: {} expressions failed (see {})", failed, (a.out / "session.json").string()));
  // Rigging, then the bilinear model, once every expression is in.
  if (a.rig && done >= 2) {
    RigArgs ra;
    ra.common = a.common;
    ra.session_out = a.out;
    ra.allow_missing = true;  // a session of fewer than 20 expressions is rigged from what it has (logged)
    ra.write_obj = true;
    auto rig = RunRig(ra);
    if (!rig.ok()) return rig.error().WithContext("session: rig");
    if (!a.model_dir.empty()) {
      if (Status st = AddToModel(a.model_dir, *rig, a.identity_rank, a.common.threads); !st.ok()) {
        return st.error().WithContext("session: model");
      }
    }
  }
  return OkStatus();
}

namespace {
void LogEvalRow(const std::string& name, const TruthError& e, const TruthBars& bars) {
  std::string over;
  for (int l : e.LandmarksOver(bars)) over += fmt::format(" {}:{:.2f}", l, e.landmark_mm(l));
  Log()->info(
      "{:<14} face mean {:.3f} p95 {:.3f} max {:.3f} | narrow {:.3f} | rigidly aligned {:.3f} | worst landmark "
      "{:2d} {:.2f} mm{}{}",
      name, e.face_mean_mm, e.face_p95_mm, e.face_max_mm, e.narrow_face_mean_mm, e.face_mean_rigid_mm, e.worst_landmark,
      e.landmark_max_mm(), e.Within(bars) ? "" : "  OVER", over.empty() ? "" : " (" + over.substr(1) + ")");
}

}  // namespace

Status RunEval(const EvalArgs& a) {
  const TruthBars bars{a.max_face_mean_mm, a.max_landmark_mm};
  FR_RETURN_IF_ERROR(bars.Check());
  std::vector<EvalItem> items;
  if (!a.session_out.empty()) {
    if (!a.tu.empty() || !a.truth.empty())
      return MakeError(ErrorCode::kInvalidArgument, "eval: give --session-out or --tu/--truth, not both");
    if (a.db.empty())
      return MakeError(ErrorCode::kInvalidArgument, "eval: --session-out needs --db (the rigd database)");
    FR_ASSIGN_OR_RETURN(auto it, SessionEvalItems(a.session_out, a.db));
    items = std::move(it);
  } else {
    if (a.tu.empty() || a.truth.empty())
      return MakeError(ErrorCode::kInvalidArgument, "eval: give --tu and --truth, or --session-out and --db");
    items.push_back({a.tu.stem().string(), a.tu, a.truth, {}, {}});
  }
  TemplateOptions to;
  to.ict_dir = a.common.ict_dir;
  to.expressions = false;
  to.identities = 0;
  FR_ASSIGN_OR_RETURN(auto tmpl, LoadTemplate(to));
  json rows = json::array();
  int over = 0;
  double worst_mean = 0, worst_landmark = 0;
  for (const auto& item : items) {
    auto tu = ReadMesh(item.tu, {});
    if (!tu.ok()) return tu.error().WithContext(item.name);
    auto truth = ReadMesh(item.truth, {});
    if (!truth.ok()) return truth.error().WithContext(item.name);
    if (!item.calibration.empty()) {
      // The calibrated rig frame into the truth's, through the cameras.
      auto est = ReadParamsJson(item.calibration);
      auto tru = ReadParamsJson(item.truth_params);
      if (!est.ok() || !tru.ok()) return (!est.ok() ? est.error() : tru.error()).WithContext(item.name + ": eval gauge");
      auto g = FitCameraCentres(*est, *tru, /*with_scale=*/true);
      if (!g) return MakeError(ErrorCode::kInvalidArgument, item.name + ": eval gauge: fewer than 3 common cameras");
      tu->V = g->Apply(tu->V);
    }
    auto e = CompareToTruth(tmpl, tu->V, truth->V);
    if (!e.ok()) return e.error().WithContext(item.name + " (" + item.tu.string() + ")");
    LogEvalRow(item.name, *e, bars);
    json r = e->ToJson(bars);
    r["expression"] = item.name;
    r["tu"] = item.tu.string();
    r["truth"] = item.truth.string();
    rows.push_back(r);
    over += !e->Within(bars);
    worst_mean = std::max(worst_mean, e->face_mean_mm);
    worst_landmark = std::max(worst_landmark, e->landmark_max_mm());
  }
  Log()->info(
      "eval: {} of {} within the bars (face mean <= {} mm, landmarks <= {} mm); worst face mean {:.3f}, worst landmark "
      "{:.2f} mm",
      items.size() - over, items.size(), bars.face_mean_mm, bars.landmark_mm, worst_mean, worst_landmark);
  fs::path out = a.out.empty() && !a.session_out.empty() ? a.session_out / "eval.json" : a.out;
  if (!out.empty()) {
    json j{{"expressions", rows},
           {"within_bars", items.size() - over},
           {"count", items.size()},
           {"worst_face_mean_mm", worst_mean},
           {"worst_landmark_mm", worst_landmark}};
    FR_RETURN_IF_ERROR(AtomicWriteFile(out, j.dump(1)));
    Log()->info("eval -> {}", out.string());
  }
  if (a.check && over > 0) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("eval: {} of {} outside the bars", over, items.size()));
  }
  return OkStatus();
}

}  // namespace facerig::recon
