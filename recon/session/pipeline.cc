#include "recon/session/pipeline.h"

#include <fmt/format.h>

#include <algorithm>
#include <functional>
#include <map>

#include "common/base/log.h"
#include "common/base/time.h"
#include "common/camera/rig_io.h"
#include "common/fs/atomic_file.h"
#include "common/fs/checksum.h"
#include "common/protocol/expression_protocol.h"
#include "common/session/layout.h"
#include "recon/landmarks/landmark_file.h"
#include "recon/session/capture_stages.h"
#include "recon/session/stage_ledger.h"

#ifndef FACERIG_VERSION
#define FACERIG_VERSION "unknown"
#endif

namespace facerig::recon {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
auto Log() { return Logger("recon.session"); }

// What one capture's stages share: the inputs known up front and what is loaded on demand (a stage
// that is skipped loads nothing).
struct CaptureWork {
  CaptureWork(const SessionOptions& options, const Template& t, std::string expression, fs::path folder,
              fs::path cameras)
      : o(options), tmpl(t), name(std::move(expression)), out(std::move(folder)), params(std::move(cameras)) {}
  const SessionOptions& o;
  const Template& tmpl;
  std::string name;
  fs::path out;                 // <out>/<expression>
  fs::path params;              // the cameras
  std::vector<fs::path> files;  // verified photos and their serials
  std::vector<std::string> serials;
  json photos_in;  // [[serial, sha256], ...] as rigd recorded them
  std::string cameras_sha;
  fs::path scan_path, landmarks_path;
  std::optional<std::vector<Photo>> photos;
  std::optional<Mesh> scan;
  std::optional<SurfaceIndex> scan_index;
  ScanInput scan_input;

  Result<const std::vector<Photo>*> Photos() {
    if (!photos) {
      FR_ASSIGN_OR_RETURN(auto cams, ReadParamsJson(params));
      FR_ASSIGN_OR_RETURN(auto p, LoadPhotosLogged(cams, files, serials));
      photos = std::move(p);
    }
    return &*photos;
  }
  Result<const SurfaceIndex*> Scan() {
    if (!scan) {
      FR_ASSIGN_OR_RETURN(auto m,
                          LoadScan(scan_path, o.scans == ScanSource::kMvs ? LengthUnit::kMillimetre : LengthUnit::kAuto,
                                   o.strict_manifold, &scan_input));
      scan = std::move(m);
      scan_index.emplace(scan->V, scan->F);  // one BVH for the landmark snap, registration and the maps
    }
    return &*scan_index;
  }
};

// Runs `stage` unless the ledger has it fresh for `inputs`; records it after a successful run.
Status RunStage(StageLedger& ledger, const SessionOptions& o, const std::string& stage, json inputs,
                const std::vector<std::string>& outputs, ExpressionResult* er, const std::function<Status()>& run) {
  inputs["recon_version"] = FACERIG_VERSION;
  StageRun sr;
  sr.stage = stage;
  sr.why = o.resume ? ledger.WhyStale(stage, inputs) : "--no-resume";
  if (sr.why.empty()) {
    sr.skipped = true;
    Log()->info("{}: {} skipped (its outputs match their inputs)", er->expression, stage);
    er->stages.push_back(sr);
    return OkStatus();
  }
  Log()->info("{}: {} ({})", er->expression, stage, sr.why);
  FR_RETURN_IF_ERROR(ledger.Forget(stage));
  Stopwatch t;
  Status s = run();
  sr.seconds = t.s();
  er->stages.push_back(sr);
  if (!s.ok()) return s.error().WithContext(stage);
  return ledger.Record(stage, inputs, outputs, sr.seconds);
}

Result<std::string> Digest(const fs::path& p) {
  auto d = FileDigest(p);
  if (!d.ok()) return d.error().WithContext("checksum");
  return d;
}

// The neutral's TU mesh and reference surface, read back from its folder when an expression's
// registration runs (the same files whether the neutral ran now or in an earlier run).
struct Neutral {
  fs::path folder;
  std::string tu_sha, reference_sha;
  std::optional<Mesh> tu;
  std::optional<ReferenceSurface> reference;
  bool reference_loaded = false;
  Status Load() {
    if (!tu) {
      FR_ASSIGN_OR_RETURN(auto m, ReadMesh(folder / "tu.obj", {}));
      tu = std::move(m);
    }
    if (!reference_loaded) {
      reference_loaded = true;
      std::error_code ec;
      if (fs::exists(folder / "reference.json", ec)) {
        FR_ASSIGN_OR_RETURN(auto r, ReadReferenceJson(folder / "reference.json"));
        reference = std::move(r);
      }
    }
    return OkStatus();
  }
};

// The landmark model: hashed and loaded once per session, and loaded only if a landmarks stage runs.
struct LandmarkModel {
  std::string sha;
  std::optional<FaceLandmarker> model;
  Result<const FaceLandmarker*> Get(const fs::path& path) {
    if (!model) {
      FR_ASSIGN_OR_RETURN(auto m, FaceLandmarker::Load(path));
      model = std::move(m);
    }
    return &*model;
  }
};

// Records each capture's raw scan in the session database (session::Store::RecordRawScan). recon
// reads the database read-only; this one writer is opened when a scan has no row yet. A database
// that cannot be written (permissions, a read-only copy) is warned about once and the session goes
// on: its scans are in the output folder and session.json either way.
struct ScanRecorder {
  const SessionOptions& o;
  session::Store& reader;
  int64_t calibration_id = 0;
  std::unique_ptr<session::Store> writer;
  bool broken = false;

  // The row of `w`'s scan (whose checksum is `sha`), recorded unless it exists; 0 when not recorded.
  int64_t Record(CaptureWork& w, int64_t capture_id, const std::string& sha) {
    if (!o.record_scans || broken) return 0;
    const std::string path = fs::absolute(w.scan_path).lexically_normal().string();
    auto rows = reader.RawScansOf(capture_id);
    if (rows.ok())
      for (const auto& r : *rows)
        if (r.sha256 == sha && r.path == path) return r.id;
    session::RawScanRow row;
    row.capture_id = capture_id;
    row.source = o.scans == ScanSource::kMvs        ? session::RawScanSource::kMvs
                 : o.scans == ScanSource::kSimTruth ? session::RawScanSource::kSimTruth
                                                    : session::RawScanSource::kFile;
    row.calibration_id = calibration_id;
    row.path = path;
    row.sha256 = sha;
    std::error_code ec;
    row.bytes = int64_t(fs::file_size(w.scan_path, ec));
    if (!w.Scan().ok()) return 0;  // the stages that need the scan report why it does not load
    const Mesh& m = *w.scan;
    row.vertices = m.V.rows();
    row.faces = m.F.rows();
    for (int f = 0; f < m.F.rows(); ++f) {
      Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
      row.area_mm2 += 0.5 * (b - a).cross(c - a).norm();
    }
    if (m.V.rows() > 0) {
      Eigen::Vector3d ext = m.V.colwise().maxCoeff() - m.V.colwise().minCoeff();
      for (int k = 0; k < 3; ++k) row.extent_mm[k] = ext[k];
    }
    if (o.scans == ScanSource::kMvs) {
      auto text = ReadFile(w.out / "mvs" / "mvs_report.json");
      json rep = text.ok() ? json::parse(*text, nullptr, false) : json();
      if (rep.is_object()) {
        row.fused_points = rep.value("fused_points", int64_t(0));
        row.poisson_depth = rep.value("poisson_depth", 0);
        row.footprint_mm = rep.value("footprint_mm", 0.0);
        if (rep.contains("seconds") && rep["seconds"].is_object())
          for (const auto& [k, v] : rep["seconds"].items())
            if (v.is_number()) row.seconds += v.get<double>();
      }
    }
    row.recon_version = FACERIG_VERSION;
    if (!writer) {
      auto st = session::Store::Open(o.db);
      if (!st.ok()) return Warn(w, st.error().ToString());
      writer = std::move(*st);
    }
    auto id = writer->RecordRawScan(row);
    if (!id.ok()) return Warn(w, id.error().ToString());
    Log()->info("{}: raw scan recorded (raw_scans row {}: {} vertices, {:.0f} cm2)", w.name, *id, row.vertices,
                row.area_mm2 / 100.0);
    return *id;
  }
  int64_t Warn(const CaptureWork& w, const std::string& why) {
    broken = true;
    Log()->warn(
        "{}: raw scans are not recorded in {} ({}); they are in {} and session.json (--no-record-scans "
        "silences this)",
        w.name, o.db.string(), why, o.out.string());
    return 0;
  }
};

Status ReconstructCapture(CaptureWork& w, const std::map<std::string, double>* weights, Neutral* neutral,
                          LandmarkModel* lm_model, ScanRecorder* recorder, ExpressionResult* er) {
  StageLedger ledger = StageLedger::Open(w.out);
  const SessionOptions& o = w.o;
  // 1. The scan.
  if (o.scans == ScanSource::kMvs) {
    json in{{"photos", w.photos_in}, {"cameras", w.cameras_sha}, {"options", o.mvs.ToJson()}};
    if (Status st1 = RunStage(ledger, o, "mvs", in, {"scan.ply", "mvs/mvs_report.json"}, er,
                              [&]() -> Status {
                                FR_ASSIGN_OR_RETURN(const std::vector<Photo>* photos, w.Photos());
                                MvsOptions mo = o.mvs;
                                if (o.threads > 0 && mo.threads == 0) mo.threads = o.threads;
                                Mesh mvs_scan;
                                FR_ASSIGN_OR_RETURN(MvsReport rep,
                                                    RunMvs(*photos, w.out / "mvs", mo, &mvs_scan,
                                                           [&](const std::string& stage, int d, int n) {
                                                             if (stage == "depth" && (d % 10 == 0 || d == n))
                                                               Log()->info("{}: mvs depth maps {}/{}", w.name, d, n);
                                                           }));
                                FR_RETURN_IF_ERROR(WriteMesh(w.scan_path, mvs_scan));
                                Log()->info("{}: mvs scan {} vertices from {} fused points (Poisson depth {})", w.name,
                                            rep.scan_vertices, rep.fused_points, rep.poisson_depth);
                                return OkStatus();
                              });
        !st1.ok())
      return st1;
  }
  // A stage's outputs were hashed when it was found fresh or recorded: taken from the ledger.
  std::string scan_sha;
  if (o.scans == ScanSource::kMvs) {
    scan_sha = ledger.OutputDigest("mvs", "scan.ply");
  } else {
    FR_ASSIGN_OR_RETURN(scan_sha, Digest(w.scan_path));
  }
  if (scan_sha == "absent")
    return MakeError(ErrorCode::kNotFound, fmt::format("scan {} does not exist", w.scan_path.string()));
  er->raw_scan = recorder->Record(w, er->capture, scan_sha);
  // 2. Landmarks.
  json lm_source = FileLandmarkSource(o.landmarks == LandmarkOrigin::kOracle);
  std::string lm_sha;
  if (o.landmarks == LandmarkOrigin::kDetected) {
    json in{{"photos", w.photos_in}, {"cameras", w.cameras_sha}, {"model", lm_model->sha}, {"scan", scan_sha}};
    if (Status st2 = RunStage(ledger, o, "landmarks", in, {"landmarks.json", "landmarks_report.json"}, er,
                              [&]() -> Status {
                                FR_ASSIGN_OR_RETURN(const FaceLandmarker* m, lm_model->Get(o.landmark_model));
                                FR_ASSIGN_OR_RETURN(const std::vector<Photo>* photos, w.Photos());
                                FR_ASSIGN_OR_RETURN(const SurfaceIndex* index, w.Scan());
                                FR_ASSIGN_OR_RETURN(AutoLandmarks lm, AutoLandmarksOf(*photos, *m, index));
                                FR_RETURN_IF_ERROR(WriteLandmarks(w.landmarks_path, lm.landmarks, lm.confidence));
                                return AtomicWriteFile(w.out / "landmarks_report.json", lm.Report().dump(1));
                              });
        !st2.ok())
      return st2;
    lm_sha = ledger.OutputDigest("landmarks", "landmarks.json");
  } else {
    FR_ASSIGN_OR_RETURN(lm_sha, Digest(w.landmarks_path));
  }
  if (lm_sha == "absent")
    return MakeError(ErrorCode::kNotFound, fmt::format("landmarks {} do not exist", w.landmarks_path.string()));
  // 3. Registration.
  json reg_in{{"scan", scan_sha},
              {"landmarks", lm_sha},
              {"landmark_origin", LandmarkOriginName(o.landmarks)},
              {"expression", w.name},
              {"basis", ExpressionBasisName(o.expression_basis)},
              {"reference_follow_mm", o.reference_follow_mm},
              {"reference_field_mm", o.reference_field_mm},
              {"model_field_mm", o.model_field_mm},
              {"expression_field_mm", o.expression_field_mm},
              {"strict_manifold", o.strict_manifold}};
  // An MVS scan is in the cameras' frame: they say which vertices it could show.
  const int observe_views = o.observe_views >= 0 ? o.observe_views : o.mvs.fusion_min_pixels;
  const bool scan_cameras = o.scans == ScanSource::kMvs && observe_views > 0;
  if (scan_cameras) {
    reg_in["observe_views"] = observe_views;
    reg_in["cameras"] = w.cameras_sha;
  }
  if (weights) {
    reg_in["weights"] = *weights;
    reg_in["neutral_tu"] = neutral->tu_sha;
    reg_in["neutral_reference"] = neutral->reference_sha;
  }
  if (Status st3 = RunStage(
          ledger, o, "register", reg_in,
          {"tu.obj", "reference.obj", "reference.json", "report.json", "report_heatmap.png", "report_overlay.png"}, er,
          [&]() -> Status {
            FR_ASSIGN_OR_RETURN(const SurfaceIndex* index, w.Scan());
            FR_ASSIGN_OR_RETURN(LandmarkSet lms, ReadLandmarkSet(w.landmarks_path));
            json source = lm_source;
            if (o.landmarks == LandmarkOrigin::kDetected) {
              auto text = ReadFile(w.out / "landmarks_report.json");
              if (text.ok()) source = json::parse(*text, nullptr, false);
            }
            if (weights) FR_RETURN_IF_ERROR(neutral->Load());
            // Detected landmarks are a detector's; a file's (or the oracle's) were placed on the scan.
            RegisterOptions ro;
            ro.landmark_source =
                o.landmarks == LandmarkOrigin::kDetected ? LandmarkSource::kDetected : LandmarkSource::kAnnotated;
            ro.expression_mobile_landmarks = o.landmarks != LandmarkOrigin::kDetected;  // detected: the stable ones
            ro.expression_basis = o.expression_basis;
            ro.model_field_rms_mm = o.model_field_mm;
            ro.expression_field_rms_mm = o.expression_field_mm;
            ro.observe.min_views = observe_views;
            if (scan_cameras) {  // the cameras whose photos the MVS scan was made from
              FR_ASSIGN_OR_RETURN(auto cams, ReadParamsJson(w.params));
              for (const RigCamera& c : cams) {
                if (c.serial.empty() || std::find(w.serials.begin(), w.serials.end(), c.serial) != w.serials.end())
                  ro.viewpoints.centres_mm.push_back(c.Center());
              }
            }
            ReferenceOptions rfo;
            rfo.follow_scale_mm = o.reference_follow_mm;
            rfo.field_rms_mm = o.reference_field_mm;
            // A rerun must not keep an old run's reference surface when this one's fit fails.
            std::error_code ec;
            fs::remove(w.out / "reference.obj", ec);
            fs::remove(w.out / "reference.json", ec);
            FR_ASSIGN_OR_RETURN(Registered reg,
                                RegisterToFolder(w.tmpl, *w.scan, lms.mm, lms.confidence, source, w.scan_input, weights,
                                                 weights ? &*neutral->tu : nullptr,
                                                 weights && neutral->reference ? &*neutral->reference : nullptr, ro,
                                                 rfo, w.name, w.out, index));
            (void)reg;  // its files are the stage's outputs; downstream reads them back
            return OkStatus();
          });
      !st3.ok())
    return st3;
  const std::string tu_sha = ledger.OutputDigest("register", "tu.obj");
  const std::string ref_sha = ledger.OutputDigest("register", "reference.obj");
  if (!weights) {
    neutral->tu_sha = tu_sha;
    neutral->reference_sha = ledger.OutputDigest("register", "reference.json");
  }
  std::optional<Mesh> tu;
  auto load_tu = [&]() -> Status {
    if (!tu) {
      FR_ASSIGN_OR_RETURN(auto m, ReadMesh(w.out / "tu.obj", {}));
      tu = std::move(m);
    }
    return OkStatus();
  };
  // 4. The displacement map.
  json dp_in{{"tu", tu_sha},
             {"scan", scan_sha},
             {"reference", ref_sha},
             {"size", o.dpmap_size},
             {"scale_mm", o.dpmap_scale_mm}};
  if (Status st4 = RunStage(ledger, o, "dpmap", dp_in, {"dpmap.png", "dpmap_mask.png", "dpmap.exr", "dpmap.json"}, er,
                            [&]() -> Status {
                              FR_RETURN_IF_ERROR(load_tu());
                              FR_ASSIGN_OR_RETURN(const SurfaceIndex* index, w.Scan());
                              std::optional<Mesh> reference;
                              if (ref_sha != "absent") {
                                FR_ASSIGN_OR_RETURN(auto r, ReadMesh(w.out / "reference.obj", {}));
                                reference = std::move(r);
                              }
                              return DisplacementToFiles(*tu, *index, reference ? &*reference : nullptr, o.dpmap_size,
                                                         o.dpmap_scale_mm, o.threads, w.out / "dpmap");
                            });
      !st4.ok())
    return st4;
  // 5. The texture.
  json tx_in{{"tu", tu_sha},     {"photos", w.photos_in},  {"cameras", w.cameras_sha},
             {"scan", scan_sha}, {"size", o.texture_size}, {"exposure_compensation", o.texture_exposure_compensation}};
  return RunStage(ledger, o, "texture", tx_in, {"texture.png", "texture_views.png", "texture_gains.json"}, er,
                  [&]() -> Status {
                    FR_RETURN_IF_ERROR(load_tu());
                    FR_ASSIGN_OR_RETURN(const std::vector<Photo>* photos, w.Photos());
                    FR_ASSIGN_OR_RETURN(const SurfaceIndex* index, w.Scan());
                    (void)index;  // the scan occludes; its BVH is built once with it
                    return TextureToFiles(*tu, *photos, &*w.scan, o.texture_size, o.threads,
                                          o.texture_exposure_compensation, w.out / "texture");
                  });
}

}  // namespace

const char* ScanSourceName(ScanSource s) {
  switch (s) {
    case ScanSource::kMvs:
      return "multi-view stereo of the photos (recon/mvs, colmap stereo_fusion)";
    case ScanSource::kFiles:
      return "files";
    case ScanSource::kSimTruth:
      return "simulator truth (mesh_dense.ply; ablation)";
  }
  return "?";
}
const char* LandmarkOriginName(LandmarkOrigin l) {
  switch (l) {
    case LandmarkOrigin::kDetected:
      return "automatic";
    case LandmarkOrigin::kFile:
      return "files";
    case LandmarkOrigin::kOracle:
      return "oracle (simulator truth)";
  }
  return "?";
}
const char* CameraSourceName(CameraSource c) {
  switch (c) {
    case CameraSource::kRigCalibration:
      return "rig calibration";
    case CameraSource::kFile:
      return "file";
    case CameraSource::kSimTruth:
      return "simulator truth (params.json)";
  }
  return "?";
}

Status SessionOptions::Check() const {
  auto bad = [](const std::string& m) { return MakeError(ErrorCode::kInvalidArgument, "session: " + m); };
  if (out.empty()) return bad("--out is required");
  if (db.empty()) return bad("--db is required");
  if (scans == ScanSource::kFiles && scan_dir.empty()) return bad("scans from files need --scans DIR");
  if (scans == ScanSource::kMvs) FR_RETURN_IF_ERROR(mvs.Check());
  if (landmarks == LandmarkOrigin::kDetected && landmark_model.empty())
    return bad(
        "landmarks come from --landmark-model (automatic), --scans DIR (<expression>.json) or --oracle-landmarks "
        "(ablation)");
  if (landmarks == LandmarkOrigin::kFile && scan_dir.empty())
    return bad("landmarks from files need --scans DIR (<expression>.json)");
  if (cameras == CameraSource::kFile && calibration.empty()) return bad("cameras from a file need --calibration");
  if (expressions_file.empty()) return bad("--expressions (the expressions' blendshape weights) is required");
  if (dpmap_size < 16 || texture_size < 16) return bad("--dpmap-size and --texture-size must be >= 16");
  if (!(dpmap_scale_mm > 0)) return bad("--dpmap-scale-mm must be > 0");
  if (!(reference_follow_mm >= 0)) return bad("--reference-follow-mm must be >= 0 (0 = off)");
  if (!(reference_field_mm >= 0)) return bad("--reference-field-mm must be >= 0 (0 = off)");
  if (!(model_field_mm >= 0) || !(expression_field_mm >= 0))
    return bad("--model-field-mm and --expression-field-mm must be >= 0 (0 = off)");
  if (observe_views < -1)
    return bad("--observe-views must be >= 0 (0 = off), or -1 (as many as the MVS fusion needs per point)");
  return OkStatus();
}

json SessionResult::ToJson() const {
  json a = json::array();
  for (const auto& e : expressions) {
    json st = json::array();
    for (const auto& s : e.stages)
      st.push_back({{"stage", s.stage}, {"skipped", s.skipped}, {"why", s.why}, {"seconds", s.seconds}});
    json row{{"expression", e.expression}, {"capture", e.capture}, {"take", e.take}, {"stages", st}};
    if (e.raw_scan > 0) row["raw_scan"] = e.raw_scan;
    if (e.error) {
      row["error"] = e.error->ToString();
    } else {
      row["folder"] = e.folder.string();
      row["params"] = e.params.string();
    }
    a.push_back(row);
  }
  return a;
}

Result<SessionCalibration> FindSessionCalibration(session::Store& store, int64_t first_capture_id) {
  FR_ASSIGN_OR_RETURN(auto row, store.LatestRigCalibration(first_capture_id));
  if (!row) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     "no rig calibration from before this session's captures: photograph the target "
                     "(`rigctl calibrate-rig`), run `recon calibrate --db ...`, or give --calibration params.json");
  }
  SessionCalibration s;
  s.id = row->id;
  s.params = session::Layout::CamerasFile(row->folder);
  s.median_reproj_px = row->median_reproj_px;
  s.moved = row->moved;
  return s;
}

Result<SessionResult> ReconstructSession(const Template& tmpl, const SessionOptions& o) {
  FR_RETURN_IF_ERROR(o.Check());
  FR_ASSIGN_OR_RETURN(auto store, session::Store::OpenReadOnly(o.db));
  int64_t sid = o.session;
  if (sid == 0) {  // the newest: session ids are dense from 1
    while (store->GetSession(sid + 1).ok()) ++sid;
    if (sid == 0) return MakeError(ErrorCode::kNotFound, fmt::format("{}: no sessions", o.db.string()));
  }
  auto session = store->GetSession(sid);
  if (!session.ok()) return session.error().WithContext("session");
  FR_ASSIGN_OR_RETURN(auto caps, store->CapturesOfSession(sid));
  // The cameras: the rig calibration from before the session (default), a file, or the ablation.
  fs::path calibration = o.calibration;
  json calibration_source = o.calibration.string();
  if (o.cameras == CameraSource::kSimTruth) {
    calibration_source = CameraSourceName(o.cameras);
  } else if (o.cameras == CameraSource::kRigCalibration) {
    int64_t first = caps.empty() ? 0 : caps.front().id;
    for (const auto& c : caps) first = std::min(first, c.id);
    auto cal = FindSessionCalibration(*store, first);
    if (!cal.ok()) return cal.error().WithContext(fmt::format("session {}", session->name));
    calibration = cal->params;
    calibration_source = {{"rig_calibration", cal->id},
                          {"params", cal->params.string()},
                          {"median_reproj_px", cal->median_reproj_px},
                          {"moved", cal->moved}};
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
  if (!latest.count("neutral"))
    return MakeError(ErrorCode::kFailedPrecondition, fmt::format("session {}: no neutral capture", session->name));
  FR_ASSIGN_OR_RETURN(auto defs, LoadExpressions(o.expressions_file, tmpl.model->expression_names));
  std::vector<std::string> order{"neutral"};
  for (const auto& [name, c] : latest)
    if (name != "neutral") order.push_back(name);

  SessionResult result;
  result.session = session->name;
  result.subject = session->subject_code;
  Stopwatch total;
  Neutral neutral;
  neutral.folder = o.out / "neutral";
  LandmarkModel lm_model;
  ScanRecorder recorder{o, *store, 0, nullptr, false};
  if (calibration_source.is_object()) recorder.calibration_id = calibration_source.value("rig_calibration", int64_t(0));
  if (o.landmarks == LandmarkOrigin::kDetected) {
    FR_ASSIGN_OR_RETURN(lm_model.sha, Digest(o.landmark_model));
    if (lm_model.sha == "absent")
      return MakeError(ErrorCode::kNotFound,
                       fmt::format("--landmark-model {} does not exist", o.landmark_model.string()));
  }
  for (size_t k = 0; k < order.size(); ++k) {
    const std::string& name = order[k];
    const session::CaptureRow& c = latest[name];
    Log()->info("[{}/{}] {} (capture {}, take {})", k + 1, order.size(), name, c.id, c.take);
    ExpressionResult er;
    er.expression = name;
    er.capture = c.id;
    er.take = c.take;
    er.folder = o.out / name;
    const fs::path folder(c.folder);
    er.params = o.cameras == CameraSource::kSimTruth ? session::Layout::TruthDir(folder) / "params.json" : calibration;
    CaptureWork w(o, tmpl, name, er.folder, er.params);
    w.scan_path = o.scans == ScanSource::kSimTruth ? session::Layout::TruthDir(folder) / "mesh_dense.ply"
                  : o.scans == ScanSource::kMvs    ? er.folder / "scan.ply"
                                                   : o.scan_dir / (name + ".ply");
    w.landmarks_path = o.landmarks == LandmarkOrigin::kOracle ? session::Layout::TruthDir(folder) / "landmarks3d.json"
                       : o.landmarks == LandmarkOrigin::kDetected ? er.folder / "landmarks.json"
                                                                  : o.scan_dir / (name + ".json");
    Status s = [&]() -> Status {
      FR_RETURN_IF_ERROR(MakeDirsDurable(er.folder));
      FR_ASSIGN_OR_RETURN(w.cameras_sha, Digest(er.params));
      if (w.cameras_sha == "absent")
        return MakeError(ErrorCode::kNotFound, fmt::format("cameras {} do not exist", er.params.string()));
      FR_ASSIGN_OR_RETURN(auto images, store->ImagesOf(c.id));
      std::sort(images.begin(), images.end(),
                [](const session::ImageRow& a, const session::ImageRow& b) { return a.serial < b.serial; });
      w.photos_in = json::array();
      for (const auto& im : images) {
        if (im.state != session::ImageState::kVerified || im.path.empty()) continue;
        w.files.push_back(im.path);
        w.serials.push_back(im.serial);
        w.photos_in.push_back({im.serial, im.sha256});
      }
      std::map<std::string, double> weights;
      if (name != "neutral") {
        const ExpressionDef* d = FindExpression(defs, name);
        if (!d)
          return MakeError(ErrorCode::kInvalidArgument,
                           fmt::format("unknown expression '{}' (see {})", name, o.expressions_file.string()));
        weights = d->weights;
      }
      return ReconstructCapture(w, name == "neutral" ? nullptr : &weights, &neutral, &lm_model, &recorder, &er);
    }();
    for (const auto& st : er.stages) (st.skipped ? result.stages_skipped : result.stages_run)++;
    if (!s.ok()) {
      er.error = s.error().WithContext(fmt::format("{} (capture {})", name, c.id));
      Log()->error("{}", er.error->ToString());
      ++result.failed;
      result.expressions.push_back(std::move(er));
      if (name == "neutral") break;  // the expressions need its TU mesh
      continue;
    }
    ++result.done;
    result.expressions.push_back(std::move(er));
  }
  result.seconds = total.s();
  json j{{"session", result.session},
         {"subject", result.subject},
         {"expressions", result.ToJson()},
         {"done", result.done},
         {"failed", result.failed},
         {"stages_run", result.stages_run},
         {"stages_skipped", result.stages_skipped},
         {"seconds", result.seconds},
         {"scans", o.scans == ScanSource::kFiles ? json(o.scan_dir.string()) : json(ScanSourceName(o.scans))},
         {"calibration", calibration_source},
         {"landmarks", o.landmarks == LandmarkOrigin::kDetected
                           ? "automatic (" + o.landmark_model.filename().string() + ")"
                           : std::string(LandmarkOriginName(o.landmarks))}};
  FR_RETURN_IF_ERROR(MakeDirsDurable(o.out));
  FR_RETURN_IF_ERROR(AtomicWriteFile(o.out / "session.json", j.dump(1)));
  Log()->info("session {}: {} expressions reconstructed, {} failed; {} stages run, {} skipped; {:.0f} s -> {}",
              result.session, result.done, result.failed, result.stages_run, result.stages_skipped, result.seconds,
              o.out.string());
  if (result.failed > 0)
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("session: {} expressions failed (see {}); rerun the same command to resume",
                                 result.failed, (o.out / "session.json").string()));
  return result;
}

}  // namespace facerig::recon
