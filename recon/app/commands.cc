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
#include "recon/eval/scan_error.h"
#include "recon/eval/session_truth.h"
#include "recon/eval/truth_error.h"
#include "recon/landmarks/landmark_file.h"
#include "recon/register/reference_surface.h"
#include "recon/register/register.h"
#include "recon/report/quality_report.h"
#include "recon/scan/despike.h"
#include "recon/session/capture_stages.h"
#include "recon/session/pipeline.h"
#include "recon/texture/texture.h"
#include "recon/triangulate/auto_landmarks.h"

namespace facerig::recon {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
auto Log() { return Logger("recon"); }

using Timer = Stopwatch;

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
  ro.nicp.vertex_level = a.nicp_vertex_level;
  ro.detected_landmark_scale_mm = a.detected_landmark_scale_mm;
  ro.model_field_rms_mm = a.model_field_mm;
  ro.expression_field_rms_mm = a.expression_field_mm;
  ro.observe.min_views = a.observe_views;
  ro.observe_generic = a.observe_generic;
  if (!a.calibration.empty()) {
    FR_ASSIGN_OR_RETURN(auto cams, ReadParamsJson(a.calibration));
    for (const RigCamera& c : cams) ro.viewpoints.centres_mm.push_back(c.Center());
  }
  ReferenceOptions rfo;
  rfo.follow_scale_mm = a.reference_follow_mm;
  rfo.field_rms_mm = a.reference_field_mm;
  if (!expr) {
    auto tu = RegisterToFolder(tmpl, *scan, lms, lmset.confidence, FileLandmarkSource(a.landmarks_are_oracle), input,
                               nullptr, nullptr, nullptr, ro, rfo, a.scan.filename().string(), a.out);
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
  auto tu = RegisterToFolder(tmpl, *scan, lms, lmset.confidence, FileLandmarkSource(a.landmarks_are_oracle), input, &w,
                             &ntu, nref ? &*nref : nullptr, ro, rfo, a.scan.filename().string(), a.out);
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
  return DisplacementToFiles(*tu, index, reference ? &*reference : nullptr, a.size, a.scale_mm, a.threads, a.out);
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
  return TextureToFiles(tu, photos, occ ? &*occ : nullptr, a.size, a.threads, a.exposure_compensation, a.out);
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
  o.mirror = a.mirror;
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
           {"mirror", o.mirror},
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
  // The sources, typed (recon/session/pipeline.h); conflicting flags are refused by name.
  if (!a.scans.empty() && a.scans_from_sim_truth)
    return MakeError(ErrorCode::kInvalidArgument, "session: --scans and --scans-from-sim-truth exclude each other");
  if (!a.calibration.empty() && a.calibration_from_sim_truth) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "session: --calibration and --calibration-from-sim-truth exclude each other (default: the rig "
                     "calibration recon calibrate made before the session)");
  }
  if (a.oracle_landmarks && !a.landmark_model.empty()) {
    return MakeError(ErrorCode::kInvalidArgument, "session: --landmark-model and --oracle-landmarks exclude each other");
  }
  SessionOptions o;
  o.db = a.db;
  o.session = a.session;
  o.scans = a.scans_from_sim_truth ? ScanSource::kSimTruth : !a.scans.empty() ? ScanSource::kFiles : ScanSource::kMvs;
  o.scan_dir = a.scans;
  o.mvs = a.mvs;
  o.landmarks = a.oracle_landmarks          ? LandmarkOrigin::kOracle
                : !a.landmark_model.empty() ? LandmarkOrigin::kDetected
                : !a.scans.empty()          ? LandmarkOrigin::kFile
                                            : LandmarkOrigin::kDetected;  // Check() names the options
  o.landmark_model = a.landmark_model;
  o.cameras = a.calibration_from_sim_truth ? CameraSource::kSimTruth
              : !a.calibration.empty()     ? CameraSource::kFile
                                           : CameraSource::kRigCalibration;
  o.calibration = a.calibration;
  o.expressions_file = ExpressionsFile(a.common);
  o.strict_manifold = a.common.strict_manifold;
  o.threads = a.common.threads;
  o.dpmap_size = a.dpmap_size;
  o.texture_size = a.texture_size;
  o.dpmap_scale_mm = a.dpmap_scale_mm;
  o.reference_follow_mm = a.reference_follow_mm;
  o.reference_field_mm = a.reference_field_mm;
  o.model_field_mm = a.model_field_mm;
  o.expression_field_mm = a.expression_field_mm;
  o.observe_views = a.observe_views;
  o.texture_exposure_compensation = a.texture_exposure_compensation;
  o.expression_basis = a.expression_basis;
  o.resume = a.resume;
  o.record_scans = a.record_scans;
  o.out = a.out;
  FR_RETURN_IF_ERROR(o.Check());
  FR_ASSIGN_OR_RETURN(auto tmpl, LoadTmpl(a.common, true));
  FR_ASSIGN_OR_RETURN(SessionResult result, ReconstructSession(tmpl, o));
  const int done = result.done;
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

void LogScanRow(const std::string& name, const ScanTruthReport& r) {
  const ScanError& e = r.error;
  Log()->info(
      "{:<14} scan accuracy median {:.3f} p90 {:.3f} mean {:.3f} | completeness {:.1f} % within {:.2f} "
      "(median {:.3f}) | overall {:.3f} mm (footprint {:.3f} mm){}",
      name, e.accuracy_median_mm, e.accuracy_p90_mm, e.accuracy_mean_mm, 100 * e.completeness_fraction,
      r.bars.complete_within_fp * r.footprint_mm, e.completeness_median_mm, e.overall_mm, r.footprint_mm,
      r.Within() ? "" : "  OVER");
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
    items.push_back({a.tu.stem().string(), a.tu, a.truth, {}, {}, a.scan});
  }
  if (!a.scans)
    for (auto& item : items) item.scan.clear();
  TemplateOptions to;
  to.ict_dir = a.common.ict_dir;
  to.expressions = false;
  to.identities = 0;
  FR_ASSIGN_OR_RETURN(auto tmpl, LoadTemplate(to));
  json rows = json::array();
  int over = 0, scans = 0, scans_over = 0;
  double worst_mean = 0, worst_landmark = 0;
  for (const auto& item : items) {
    auto tu = ReadMesh(item.tu, {});
    if (!tu.ok()) return tu.error().WithContext(item.name);
    auto truth = ReadMesh(item.truth, {});
    if (!truth.ok()) return truth.error().WithContext(item.name);
    std::optional<Mesh> scan;
    if (!item.scan.empty()) {
      auto sm = ReadMesh(item.scan, {});
      if (!sm.ok()) return sm.error().WithContext(item.name + ": eval scan");
      scan = std::move(*sm);
    }
    if (!item.calibration.empty()) {
      // The calibrated rig frame into the truth's, through the cameras.
      auto est = ReadParamsJson(item.calibration);
      auto tru = ReadParamsJson(item.truth_params);
      if (!est.ok() || !tru.ok()) return (!est.ok() ? est.error() : tru.error()).WithContext(item.name + ": eval gauge");
      auto g = FitCameraCentres(*est, *tru, /*with_scale=*/true);
      if (!g) return MakeError(ErrorCode::kInvalidArgument, item.name + ": eval gauge: fewer than 3 common cameras");
      tu->V = g->Apply(tu->V);
      if (scan) scan->V = g->Apply(scan->V);
    }
    auto e = CompareToTruth(tmpl, tu->V, truth->V);
    if (!e.ok()) return e.error().WithContext(item.name + " (" + item.tu.string() + ")");
    LogEvalRow(item.name, *e, bars);
    json r = e->ToJson(bars);
    r["expression"] = item.name;
    r["tu"] = item.tu.string();
    r["truth"] = item.truth.string();
    if (scan) {
      auto se = CompareScanToTruthFolder(tmpl, scan->V, scan->F, item.truth.parent_path());
      if (!se.ok()) return se.error().WithContext(item.name + " (" + item.scan.string() + ")");
      LogScanRow(item.name, *se);
      r["scan"] = se->ToJson();
      r["scan"]["file"] = item.scan.string();
      ++scans;
      scans_over += !se->Within();
    }
    rows.push_back(r);
    over += !e->Within(bars);
    worst_mean = std::max(worst_mean, e->face_mean_mm);
    worst_landmark = std::max(worst_landmark, e->landmark_max_mm());
  }
  Log()->info(
      "eval: {} of {} within the bars (face mean <= {} mm, landmarks <= {} mm); worst face mean {:.3f}, worst landmark "
      "{:.2f} mm",
      items.size() - over, items.size(), bars.face_mean_mm, bars.landmark_mm, worst_mean, worst_landmark);
  if (scans > 0) {
    Log()->info(
        "eval: {} of {} raw scans within the scan bars (accuracy median <= 0.5, p90 <= 2 footprints; "
        "completeness >= 95 % within 2)",
        scans - scans_over, scans);
  }
  fs::path out = a.out.empty() && !a.session_out.empty() ? a.session_out / "eval.json" : a.out;
  if (!out.empty()) {
    json j{{"expressions", rows},
           {"within_bars", items.size() - over},
           {"count", items.size()},
           {"worst_face_mean_mm", worst_mean},
           {"worst_landmark_mm", worst_landmark}};
    if (scans > 0) j["scans"] = {{"count", scans}, {"within_bars", scans - scans_over}};
    FR_RETURN_IF_ERROR(AtomicWriteFile(out, j.dump(1)));
    Log()->info("eval -> {}", out.string());
  }
  if (a.check && (over > 0 || scans_over > 0)) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("eval: {} of {} TU meshes and {} of {} raw scans outside the bars", over, items.size(),
                                 scans_over, scans));
  }
  return OkStatus();
}

}  // namespace facerig::recon
