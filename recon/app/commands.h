// recon's commands, callable from the `recon` binary (main.cc only parses arguments) and from tests.
// Every command logs its stages with timings, writes its outputs atomically, and returns a clear error
// (missing or unreadable input, no overlap, ...) without leaving partial files behind.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"
#include "recon/mesh/mesh.h"
#include "recon/mvs/mvs.h"
#include "recon/register/register.h"

namespace facerig::recon {

struct CommonArgs {
  std::filesystem::path ict_dir;            // empty = DefaultIctDir()
  std::filesystem::path expressions_file;   // the 20 expressions (config/expressions.json)
  int threads = 0;
  bool strict_manifold = false;             // refuse non-manifold scans instead of repairing them
};

// The expression definitions in use: --expressions, else config/expressions.json.
std::filesystem::path ExpressionsFileOf(const CommonArgs& c);

struct RegisterArgs {
  CommonArgs common;
  std::filesystem::path scan;               // .ply / .obj
  LengthUnit unit = LengthUnit::kAuto;
  std::filesystem::path landmarks;          // 68 landmarks: .json or MeshLab .pp
  bool landmarks_are_oracle = false;        // the file is simulator truth (ablation only); recorded in the report
  LandmarkSource landmark_source = LandmarkSource::kAnnotated;  // how far the fit trusts them (register.h)
  std::string expression = "neutral";       // a name in expressions_file
  std::filesystem::path neutral_tu;         // the subject's neutral TU mesh (required for expressions)
  std::filesystem::path neutral_reference;  // the neutral's reference.json (optional: its identity is
                                            // the prior of the expression's reference surface)
  std::string expression_landmarks = "all"; // "stable": only eye corners + nose bridge guide an expression
                                            // (for detected landmarks; see RegisterOptions)
  int model_modes = 100;
  ExpressionBasis expression_basis = ExpressionBasis::kBest;  // the expression model's basis (register.h)
  VertexLevel nicp_vertex_level = VertexLevel::kDisplacement;  // NICP's per-vertex levels (nicp.h)
  double detected_landmark_scale_mm = 2.0;                     // RegisterOptions::detected_landmark_scale_mm (0 = off)
  double reference_follow_mm = 4.0;                            // ReferenceOptions::follow_scale_mm, neutral (0 = off)
  double reference_field_mm = 2.0;                             // ReferenceOptions::field_rms_mm, neutral (0 = off)
  double model_field_mm = 1.0;                                 // RegisterOptions::model_field_rms_mm (0 = off)
  double expression_field_mm = 0.3;                            // RegisterOptions::expression_field_rms_mm (0 = off)
  std::filesystem::path calibration;        // params.json of the cameras that took the scan (optional:
                                            // RegisterOptions::viewpoints; empty = generic frontal views)
  int observe_views = 2;                    // ObservabilityOptions::min_views (0 = off)
  bool observe_generic = false;             // RegisterOptions::observe_generic (no --calibration)
  std::filesystem::path out;                // folder: tu.obj, reference.obj/.json, report.json, report_heatmap.png
};
Status RunRegister(const RegisterArgs& args);

struct DpmapArgs {
  std::filesystem::path tu, scan;
  std::filesystem::path reference;          // reference.obj from `recon register` (empty: heights over the TU mesh)
  LengthUnit unit = LengthUnit::kAuto;
  int size = 4096;
  double scale_mm = 32.0;
  std::filesystem::path out;                // stem: <out>.png .json .exr _mask.png
  int threads = 0;
};
Status RunDpmap(const DpmapArgs& args);

struct RebuildArgs {
  std::filesystem::path tu, dpmap;          // dpmap: the stem given to `recon dpmap`
  int levels = 1;
  std::filesystem::path out;                // .ply or .obj
};
Status RunRebuild(const RebuildArgs& args);

struct TextureArgs {
  std::filesystem::path tu;
  std::filesystem::path calibration;        // params.json (FaceScape layout), cameras matched by serial
  std::filesystem::path photos;             // folder of <position>_<serial>.jpg
  std::filesystem::path scan;               // optional occluder for visibility
  int size = 4096;
  bool exposure_compensation = true;        // per-camera gains divided out (texture.h)
  std::filesystem::path out;                // stem: <out>.png, <out>_views.png, <out>_gains.json
  int threads = 0;
};
Status RunTexture(const TextureArgs& args);

// Trains a 68-point shape predictor on hwsim-render folders (see detect/landmark_trainer.h); writes
// the model and <model stem>.json (held-out errors, counts, options).
struct TrainLandmarksArgs {
  std::vector<std::filesystem::path> renders;   // hwsim-render --out folders
  std::vector<std::string> views = {"F"};       // camera positions used (prefixes)
  int cascade_depth = 10, tree_depth = 4, trees_per_level = 500, oversampling = 20;
  double held_out_fraction = 0.2;
  bool mirror = true;  // LandmarkTrainOptions::mirror
  int threads = 0;
  std::filesystem::path out;                    // model file (.dat)
};
Status RunTrainLandmarks(const TrainLandmarksArgs& args);

// Automatic 3D landmarks of one capture: detector on the photos, triangulated, snapped to the scan.
struct LandmarksArgs {
  std::filesystem::path photos;                 // folder of <position>_<serial>.jpg
  std::filesystem::path calibration;            // params.json, cameras matched by serial
  std::filesystem::path model;                  // landmark model (.dat)
  std::filesystem::path scan;                   // optional: snap to it
  LengthUnit unit = LengthUnit::kAuto;
  std::filesystem::path out;                    // landmarks JSON (recon/landmarks layout); <stem>_report.json beside
};
Status RunLandmarks(const LandmarksArgs& args);

// Multi-view stereo of one capture's photos (recon/mvs/mvs.h): the raw scan and its COLMAP workspace.
struct MvsArgs {
  std::filesystem::path photos;                 // folder of <position>_<serial>.jpg
  std::filesystem::path calibration;            // params.json, cameras matched by serial
  std::filesystem::path workspace;              // COLMAP dense workspace (default <out stem>_mvs)
  MvsOptions mvs;                               // colmap executable, patch match, fusion, meshing
  std::filesystem::path out;                    // the scan (.ply, mm); <workspace>/mvs_report.json beside
};
Status RunMvsCommand(const MvsArgs& args);

// All captures of a rigd session: the latest take of each expression, neutral first.
struct SessionArgs {
  CommonArgs common;
  std::filesystem::path db;                 // rigd's SQLite database
  int64_t session = 0;                      // 0 = the newest session
  std::filesystem::path scans;              // <scans>/<expression>.ply (+ <expression>.json landmarks)
  bool scans_from_sim_truth = false;        // use each capture's truth/mesh_dense.ply as its scan (ablation)
                                            // neither: multi-view stereo of each capture's photos (default),
                                            // <out>/<expression>/scan.ply and its workspace mvs/
  MvsOptions mvs;                           // for the default scan source
  std::filesystem::path landmark_model;     // automatic landmarks from each capture's photos with this model
                                            // (expressions then use only the stable ones, see RegisterOptions)
  bool oracle_landmarks = false;            // use each capture's truth/landmarks3d.json (ablation; flagged)
                                            // neither: <scans>/<expression>.json
  std::filesystem::path calibration;        // params.json of the rig (required unless the ablation below)
  bool calibration_from_sim_truth = false;  // simulated rig: each capture's truth/params.json (ablation until
                                            // the rig is calibrated from its own photos; recorded)
  int dpmap_size = 4096, texture_size = 4096;
  bool texture_exposure_compensation = true;  // texture.h
  double dpmap_scale_mm = 32.0;             // the displacement map's smoothing scale (widest detail kept)
  double reference_follow_mm = 4.0;         // the neutral reference's follow scale (mm; 0 = off)
  double reference_field_mm = 2.0;          // the neutral reference's normal field, prior rms (mm; 0 = off)
  double model_field_mm = 1.0;              // registration's normal field, neutral scans (mm; 0 = off)
  double expression_field_mm = 0.3;         // and expressions (mm; 0 = off)
  int observe_views = -1;                   // SessionOptions::observe_views (-1 = the MVS fusion's, 0 = off)
  ExpressionBasis expression_basis = ExpressionBasis::kBest;  // the expression model's basis (register.h)
  bool rig = true;                          // last stage: the subject's 52 blendshapes (<out>/rig/rig.frrig)
  std::filesystem::path model_dir;          // and then this bilinear model updated with them (optional)
  int identity_rank = 50;                   // the model's identity rank
  bool resume = true;                       // skip stages whose outputs match their inputs (--no-resume)
  bool record_scans = true;                 // raw scans into the database's raw_scans (--no-record-scans)
  std::filesystem::path out;                // <out>/<expression>/{tu.obj, dpmap.*, texture.*, report.*}
};
// recon/session/pipeline.h does the work; then the rig and the model.
Status RunSession(const SessionArgs& args);

// Accuracy against the simulated rig's ground truth (recon/eval/truth_error.h): either one TU mesh
// against one truth mesh, or every expression of a `recon session` output against its capture's
// truth/mesh_base.obj (found through the rigd database). Writes a JSON report and logs a table.
struct EvalArgs {
  CommonArgs common;
  std::filesystem::path tu, truth;                       // one pair (and optionally its raw scan), or:
  std::filesystem::path scan;                            // the pair's raw scan, mm, in the truth's frame
  std::filesystem::path session_out;                     // a `recon session --out` folder (its session.json) ...
  std::filesystem::path db;                              // ... and the rigd database it came from
  double max_face_mean_mm = 0.5, max_landmark_mm = 2.0;  // the bars (TruthBars)
  bool check = false;                                    // an error when any expression is outside the bars
  bool scans = true;  // also score each MVS scan against the dense truth (DTU-style; ScanBars)
  std::filesystem::path out;                             // report; empty = <session_out>/eval.json (pair: log only)
};
Status RunEval(const EvalArgs& args);

}  // namespace facerig::recon
