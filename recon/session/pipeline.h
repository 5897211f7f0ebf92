// `recon session`: every expression of a rigd session reconstructed, neutral first (the expressions
// start from its TU mesh and their reference surfaces take its identity as prior).
//
// Per capture (the latest take of each expression), in <out>/<expression>/:
//   mvs        photos + cameras              -> scan.ply (+ mvs/, COLMAP's dense workspace)
//   landmarks  photos + cameras + scan       -> landmarks.json, landmarks_report.json
//   register   scan + landmarks (+ neutral)  -> tu.obj, reference.obj/.json, report.json + pictures
//   dpmap      TU mesh + scan + reference    -> dpmap.png/_mask.png/.exr/.json
//   texture    TU mesh + photos + scan       -> texture.png/_views.png/_gains.json
// then <out>/session.json (what ran, what was skipped, where scans, cameras and landmarks came from).
//
// Resumable: each stage is skipped when its outputs exist with the checksums recorded for the same
// inputs (stage_ledger.h, <out>/<expression>/stages.json); the photos' inputs are the sha256 rigd
// recorded for each verified image. A killed or failed run is rerun with the same command and picks
// up at the first stage whose inputs or outputs changed; --no-resume runs everything.
//
// The sources (typed): scans from multi-view stereo (default), files, or the simulator's truth
// (ablation); landmarks detected (default), from files, or the oracle (simulator truth, ablation);
// cameras from the rig calibration `recon calibrate` made before the session (default), a file, or
// the simulator's truth (ablation). Nothing here reads truth/ unless an ablation names it. The
// session is read through common/session's store, opened read-only; the one write is each capture's
// raw scan (path, checksum, cameras, statistics) into its raw_scans table (--no-record-scans: none).
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "common/session/store.h"
#include "recon/mvs/mvs.h"
#include "recon/register/register.h"
#include "recon/template/template.h"

namespace facerig::recon {

enum class ScanSource { kMvs, kFiles, kSimTruth };
enum class LandmarkOrigin { kDetected, kFile, kOracle };
enum class CameraSource { kRigCalibration, kFile, kSimTruth };
const char* ScanSourceName(ScanSource s);
const char* LandmarkOriginName(LandmarkOrigin l);
const char* CameraSourceName(CameraSource c);

struct SessionOptions {
  std::filesystem::path db;  // rigd's SQLite database (opened read-only)
  int64_t session = 0;       // 0 = the newest session
  ScanSource scans = ScanSource::kMvs;
  std::filesystem::path scan_dir;  // kFiles: <scan_dir>/<expression>.ply; LandmarkOrigin::kFile: .json beside
  MvsOptions mvs;                  // kMvs
  LandmarkOrigin landmarks = LandmarkOrigin::kDetected;
  std::filesystem::path landmark_model;  // kDetected: the 68-point model (.dat)
  CameraSource cameras = CameraSource::kRigCalibration;
  std::filesystem::path calibration;           // kFile: params.json
  std::filesystem::path expressions_file;      // the expressions' blendshape weights (config/expressions.json)
  bool strict_manifold = false;                // refuse non-manifold scans instead of repairing them
  int threads = 0;                             // 0 = all cores
  int dpmap_size = 4096, texture_size = 4096;  // texels, square
  double dpmap_scale_mm = 32.0;                // the displacement map's smoothing scale (widest detail kept)
  double reference_follow_mm = 4.0;            // the neutral reference's follow scale (ReferenceOptions; 0 = off)
  double reference_field_mm = 2.0;             // the neutral reference's normal field, prior rms (mm; 0 = off)
  double model_field_mm = 1.0;                 // registration: RegisterOptions::model_field_rms_mm (mm; 0 = off)
  double expression_field_mm = 0.3;            // registration: RegisterOptions::expression_field_rms_mm (mm; 0 = off)
  // Registration of MVS scans: a face vertex fewer than this many of the session's cameras see gives no
  // data (ObservabilityOptions::min_views; RegisterOptions::viewpoints). -1 = the fusion's own need,
  // mvs.fusion_min_pixels (a fused point needs that many views' depths); 0 = off. Scan files (--scans)
  // are of unknown origin: every point of theirs counts as measured.
  int observe_views = -1;
  bool texture_exposure_compensation = true;   // texture.h
  ExpressionBasis expression_basis = ExpressionBasis::kBest;
  bool resume = true;         // skip stages whose outputs match their inputs (see above)
  bool record_scans = true;   // record each capture's raw scan in `db`'s raw_scans (the one write recon makes there)
  std::filesystem::path out;  // <out>/<expression>/..., <out>/session.json

  Status Check() const;  // kInvalidArgument naming the option (as `recon session` spells it)
};

struct StageRun {
  std::string stage;
  bool skipped = false;
  std::string why;  // why it ran (stage_ledger.h), or empty
  double seconds = 0;
};

struct ExpressionResult {
  std::string expression;
  int64_t capture = 0;
  int take = 0;
  std::filesystem::path folder, params;  // the output folder, the cameras used
  std::vector<StageRun> stages;
  int64_t raw_scan = 0;        // its row in the session database's raw_scans (0: not recorded)
  std::optional<Error> error;  // the stage that failed, with the capture named
};

struct SessionResult {
  std::string session, subject;
  std::vector<ExpressionResult> expressions;  // neutral first
  int done = 0, failed = 0;
  int stages_run = 0, stages_skipped = 0;
  double seconds = 0;
  nlohmann::json ToJson() const;  // session.json's per-expression part
};

// Reconstructs the session and writes <out>/session.json. Fails (kFailedPrecondition) when an
// expression failed, after the others were done; the neutral failing stops the session.
Result<SessionResult> ReconstructSession(const Template& tmpl, const SessionOptions& options);

// The rig calibration for captures from `first_capture_id` on: the one made from the newest target
// photos taken before it (kFailedPrecondition naming rigctl calibrate-rig and recon calibrate if none).
struct SessionCalibration {
  int64_t id = 0;
  std::filesystem::path params;  // its params.json
  double median_reproj_px = 0;
  std::string moved;  // cameras it found moved
};
Result<SessionCalibration> FindSessionCalibration(session::Store& store, int64_t first_capture_id);

}  // namespace facerig::recon
