// recon: the offline reconstruction commands (see recon/app/commands.h and README "Reconstruction").
#include <CLI/CLI.hpp>

#include <cstdio>
#include <map>

#include "recon/app/calibrate_command.h"
#include "recon/app/commands.h"
#include "recon/app/model_commands.h"

int main(int argc, char** argv) {
  using namespace facerig::recon;
  CLI::App app{"facerig recon: scans -> TU meshes, displacement and texture maps"};
  app.require_subcommand(1);
  std::map<std::string, LengthUnit> units{{"auto", LengthUnit::kAuto}, {"mm", LengthUnit::kMillimetre},
                                          {"cm", LengthUnit::kCentimetre}, {"m", LengthUnit::kMetre}};
  std::map<std::string, ExpressionBasis> bases{{"best", ExpressionBasis::kBest},
                                               {"transfer", ExpressionBasis::kTransfer},
                                               {"additive", ExpressionBasis::kAdditive}};
  const char* basis_help = "expression model basis: best (the one closer to the scan) | transfer | additive";
  CommonArgs common;
  auto add_common = [&](CLI::App* c) {
    c->add_option("--ict-dir", common.ict_dir, "ICT FaceKit folder (default ../shared/ict-facekit)");
    c->add_option("--expressions", common.expressions_file, "expression definitions (default config/expressions.json)");
    c->add_option("--threads", common.threads, "worker threads (0 = all cores)");
    c->add_flag("--strict-manifold", common.strict_manifold,
                "refuse a non-manifold scan (default: repair it as it is read and report the repair)");
  };

  RegisterArgs reg;
  std::string oracle;
  std::map<std::string, LandmarkSource> sources{{"annotated", LandmarkSource::kAnnotated},
                                                {"detected", LandmarkSource::kDetected}};
  // The shape options `register` and `session` share (registration's normal field, the reference surface's).
  auto add_shape_options = [](CLI::App* c, double* model_field, double* expression_field, double* reference_field,
                              double* reference_follow) {
    c->add_option("--model-field-mm", *model_field,
                  "shape-model stage: prior rms (mm) of the smooth field along the normals fitted beside the identity "
                  "modes (neutral scans); 0 = the modes alone")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str();
    c->add_option("--expression-field-mm", *expression_field,
                  "expression scans: the same field beside the expression's bases, prior rms (mm); 0 = off")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str();
    c->add_option("--reference-field-mm", *reference_field,
                  "neutral scans: prior rms (mm) of the smooth field along the normals that the reference surface "
                  "fits beside the shape model's modes, before it follows the scan; 0 = the modes alone")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str();
    c->add_option("--reference-follow-mm", *reference_follow,
                  "neutral scans: the reference surface (the displacement map's zero) follows the scan's shape "
                  "wider than this wavelength, mm, where the shape model cannot; 0 = the model fit only")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str();
  };
  auto* r = app.add_subcommand("register", "register a scan to the template: the TU mesh and its quality report");
  r->add_option("--scan", reg.scan, "raw scan (.ply/.obj)")->required()->check(CLI::ExistingFile);
  r->add_option("--unit", reg.unit, "scan unit (auto detects from size)")->transform(CLI::CheckedTransformer(units));
  r->add_option("--landmarks", reg.landmarks, "68 landmarks (.json or MeshLab .pp)");
  r->add_option("--oracle-landmarks", oracle, "simulator truth landmarks3d.json (ablation only; recorded)");
  r->add_option("--expression", reg.expression, "expression name (default neutral)");
  r->add_option("--neutral-tu", reg.neutral_tu, "the subject's neutral TU mesh (expressions)");
  r->add_option("--neutral-reference", reg.neutral_reference,
                "the neutral's reference.json: its identity guides the expression's reference surface")
      ->check(CLI::ExistingFile);
  r->add_option("--expression-landmarks", reg.expression_landmarks,
                "all | stable: which landmarks guide an expression (stable for detected ones)")
      ->check(CLI::IsMember({"all", "stable"}))
      ->capture_default_str();
  r->add_option("--landmark-source", reg.landmark_source,
                "annotated (placed on the scan: held through the fit) | detected (a detector's: they fade)")
      ->transform(CLI::CheckedTransformer(sources))
      ->default_str("annotated");
  r->add_option("--model-modes", reg.model_modes, "identity modes of the shape prior (0..100)");
  r->add_option("--expression-basis", reg.expression_basis, basis_help)->transform(CLI::CheckedTransformer(bases));
  std::map<std::string, VertexLevel> vertex_levels{{"displacement", VertexLevel::kDisplacement},
                                                   {"affine", VertexLevel::kAffine}};
  r->add_option("--nicp-vertex-level", reg.nicp_vertex_level,
                "displacement (over the deformation graph's fit, a membrane: the default) | affine (Amberg's "
                "per-vertex maps): what NICP's last level solves for")
      ->transform(CLI::CheckedTransformer(vertex_levels))
      ->default_str("displacement");
  r->add_option("--detected-landmark-scale", reg.detected_landmark_scale_mm,
                "s, mm (detected landmarks): a landmark r mm from where the shape model puts its vertex "
                "guides NICP with weight exp(-r^2 / 2 s^2); 0 = off")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  add_shape_options(r, &reg.model_field_mm, &reg.expression_field_mm, &reg.reference_field_mm,
                    &reg.reference_follow_mm);
  r->add_option("--observe-views", reg.observe_views,
                "with the scan's cameras (--calibration, --observe-generic): a face vertex fewer of them see (facing "
                "them, not hidden by the face itself) gives no data, the scan's surface there being a hole's fill; "
                "0 = off")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  r->add_option("--calibration", reg.calibration,
                "params.json of the cameras that took the scan: the face vertices fewer than --observe-views of "
                "them see give no data")
      ->check(CLI::ExistingFile);
  r->add_flag("--observe-generic", reg.observe_generic,
              "without --calibration: assume a frontal rig (yaw -90..90, elevation -15..15 degrees) for which face "
              "vertices the scan could show; default: every scan point counts as measured");
  r->add_option("--out", reg.out, "output folder")->required();
  add_common(r);

  DpmapArgs dp;
  auto* d = app.add_subcommand("dpmap", "displacement map of a scan over its TU mesh");
  d->add_option("--tu", dp.tu, "TU mesh (.obj with UVs)")->required()->check(CLI::ExistingFile);
  d->add_option("--scan", dp.scan, "raw scan")->required()->check(CLI::ExistingFile);
  d->add_option("--reference", dp.reference, "reference.obj from `recon register` (heights over it; default: over the TU mesh)")
      ->check(CLI::ExistingFile);
  d->add_option("--unit", dp.unit, "scan unit")->transform(CLI::CheckedTransformer(units));
  d->add_option("--size", dp.size, "texels per side")->capture_default_str();
  d->add_option("--scale-mm", dp.scale_mm, "widest detail kept (smoothing scale, mm)")->capture_default_str();
  d->add_option("--out", dp.out, "output stem (<out>.png .json .exr _mask.png)")->required();
  d->add_option("--threads", dp.threads, "worker threads (0 = all cores)");

  RebuildArgs rb;
  auto* b = app.add_subcommand("rebuild", "detailed mesh from a TU mesh and its displacement map");
  b->add_option("--tu", rb.tu, "TU mesh")->required()->check(CLI::ExistingFile);
  b->add_option("--dpmap", rb.dpmap, "displacement map stem (as given to dpmap --out)")->required();
  b->add_option("--levels", rb.levels, "extra subdivisions (each x4 triangles)")->capture_default_str();
  b->add_option("--out", rb.out, "output mesh (.ply or .obj)")->required();

  TextureArgs tx;
  auto* t = app.add_subcommand("texture", "texture map of a TU mesh from calibrated photos");
  t->add_option("--tu", tx.tu, "TU mesh")->required()->check(CLI::ExistingFile);
  t->add_option("--calibration", tx.calibration, "params.json")->required()->check(CLI::ExistingFile);
  t->add_option("--photos", tx.photos, "folder of <position>_<serial>.jpg")->required()->check(CLI::ExistingDirectory);
  t->add_option("--scan", tx.scan, "raw scan as occluder (optional)");
  t->add_option("--size", tx.size, "texels per side")->capture_default_str();
  bool tx_raw = false;
  t->add_flag("--no-exposure-compensation", tx_raw, "blend the photos as they are, without per-camera gains");
  t->add_option("--out", tx.out, "output stem")->required();
  t->add_option("--threads", tx.threads, "worker threads (0 = all cores)");

  TrainLandmarksArgs tl;
  auto* tr = app.add_subcommand("train-landmarks", "train the 2D landmark model on hwsim-render folders of other subjects");
  tr->add_option("--renders", tl.renders, "hwsim-render --out folders (images/ + truth/)")->required()->check(CLI::ExistingDirectory);
  tr->add_option("--views", tl.views, "camera positions used, by prefix")->delimiter(',')->capture_default_str();
  tr->add_option("--cascade-depth", tl.cascade_depth, "regressors in the cascade")->capture_default_str();
  tr->add_option("--tree-depth", tl.tree_depth, "splits per tree")->capture_default_str();
  tr->add_option("--trees", tl.trees_per_level, "trees per cascade level")->capture_default_str();
  tr->add_option("--oversampling", tl.oversampling, "initial shapes per face")->capture_default_str();
  bool tl_no_mirror = false;
  tr->add_flag(
      "--no-mirror", tl_no_mirror,
      "train on the faces as rendered only (default: each also mirrored left-right, its points' sides swapped)");
  tr->add_option("--held-out", tl.held_out_fraction, "fraction of subjects held out for the error report")->capture_default_str();
  tr->add_option("--threads", tl.threads, "worker threads (0 = all cores)");
  tr->add_option("--out", tl.out, "model file (.dat); the report goes to <stem>.json")->required();
  LandmarksArgs la;
  auto* lmc = app.add_subcommand("landmarks", "automatic 3D landmarks of a capture from its photos");
  lmc->add_option("--photos", la.photos, "folder of <position>_<serial>.jpg")->required()->check(CLI::ExistingDirectory);
  lmc->add_option("--calibration", la.calibration, "params.json")->required()->check(CLI::ExistingFile);
  lmc->add_option("--model", la.model, "landmark model (recon train-landmarks, or dlib's shape_predictor_68_face_landmarks.dat)")
      ->required();
  lmc->add_option("--scan", la.scan, "raw scan to snap the points to (optional)");
  lmc->add_option("--unit", la.unit, "scan unit")->transform(CLI::CheckedTransformer(units));
  lmc->add_option("--out", la.out, "landmarks JSON (mm); <stem>_report.json beside")->required();
  // Multi-view stereo options shared by `mvs` and `session`.
  auto add_mvs = [](CLI::App* c, MvsOptions* m) {
    c->add_option("--colmap", m->colmap, "COLMAP executable (Debian's colmap 3.8; PATH lookup)")->capture_default_str();
    static const std::map<std::string, DepthEngine> engines{{"facerig", DepthEngine::kFacerig},
                                                            {"colmap", DepthEngine::kColmap}};
    c->add_option(
         "--depth-engine", m->depth_engine,
         "depth maps: facerig (CPU PatchMatch, default) or colmap (patch_match_stereo; needs COLMAP with CUDA)")
        ->transform(CLI::CheckedTransformer(engines));
    c->add_option("--pm-window-radius", m->patch_match.window_radius, "patch match window radius (px)")->capture_default_str();
    c->add_option("--pm-iterations", m->patch_match.iterations, "patch match sweeps at the coarsest level")->capture_default_str();
    c->add_option("--pm-levels", m->patch_match.levels, "patch match pyramid levels")->capture_default_str();
    c->add_option("--pm-sources", m->patch_match.num_sources, "source views per view")->capture_default_str();
    c->add_option("--pm-scene-radius-mm", m->patch_match.scene_radius_mm, "depth range about the rig centre (mm)")
        ->capture_default_str();
    c->add_option("--poisson-depth", m->poisson_depth, "Poisson octree depth (0 = from the photos' pixel footprint)")
        ->capture_default_str();
    c->add_option("--poisson-trim", m->poisson_trim, "Poisson density trim")->capture_default_str();
  };
  MvsArgs mv;
  auto* mvc = app.add_subcommand("mvs", "raw scan of one capture from its photos (multi-view stereo; COLMAP fusion)");
  mvc->add_option("--photos", mv.photos, "folder of <position>_<serial>.jpg")->required()->check(CLI::ExistingDirectory);
  mvc->add_option("--calibration", mv.calibration, "params.json")->required()->check(CLI::ExistingFile);
  mvc->add_option("--workspace", mv.workspace, "COLMAP dense workspace (default <out stem>_mvs)");
  mvc->add_option("--threads", mv.mvs.threads, "worker threads (0 = all cores)");
  mvc->add_option("--out", mv.out, "the scan (.ply, mm)")->required();
  add_mvs(mvc, &mv.mvs);
  CalibrateArgs ca;
  auto* cac = app.add_subcommand("calibrate", "the rig's cameras from photos of its calibration target (rigctl calibrate-rig)");
  cac->add_option("--db", ca.db, "rigd database (rigd.sqlite); the calibration is recorded in it")->required()->check(CLI::ExistingFile);
  cac->add_option("--capture", ca.capture, "target capture id (default: placement 0 of the newest target run)");
  cac->add_option("--rig-file", ca.rig_file, "rig file with the nominal design and the target (default config/rig.json)")
      ->check(CLI::ExistingFile);
  cac->add_option("--out", ca.out, "workspace and params.json (default <capture folder>/geometry)");
  cac->add_option("--colmap", ca.options.colmap, "COLMAP executable (Debian's colmap 3.8; PATH lookup)")->capture_default_str();
  cac->add_option("--threads", ca.options.threads, "COLMAP threads (0 = all cores)");
  cac->add_option("--moved-mm", ca.options.moved_mm,
                  "a camera whose photos moved as much as a centre offset of this (mm, across its line of sight) would "
                  "since the last calibration is named")
      ->capture_default_str();
  cac->add_option("--moved-deg", ca.options.moved_deg, "... or a turn of this (deg)")->capture_default_str();
  cac->add_flag("!--no-rig-bundle-adjustment", ca.options.rig_bundle_adjustment,
                "with several target placements, average each body's per-placement poses instead of bundle-adjusting "
                "the placements as one rig (colmap rig_bundle_adjuster)");
  cac->add_flag("--refine-intrinsics", ca.options.refine_intrinsics,
                "refine each body's focal length (measured worse than the lenses' marked ones; see README)");
  cac->add_option("--max-focal-deviation", ca.options.max_focal_deviation,
                  "refuse a calibration whose focal lengths are further than this fraction from the lenses'")
      ->capture_default_str();
  cac->add_option("--max-reproj-px", ca.options.max_median_reproj_px, "refuse a calibration with a worse median reprojection error")
      ->capture_default_str();
  const std::map<std::string, IntrinsicsSource> intrinsics_sources{
      {"auto", IntrinsicsSource::kAuto}, {"board", IntrinsicsSource::kBoard}, {"lens", IntrinsicsSource::kLens}};
  cac->add_option("--intrinsics", ca.intrinsics,
                  "each body's intrinsics: board (the newest recon calibrate-intrinsics), lens (the marked focal "
                  "lengths) or auto (board if recorded, else lens)")
      ->transform(CLI::CheckedTransformer(intrinsics_sources, CLI::ignore_case))
      ->default_str("auto");
  CalibrateIntrinsicsArgs ci;
  auto* cic = app.add_subcommand("calibrate-intrinsics",
                                 "each body's intrinsics from photos of the board (rigctl calibrate-intrinsics)");
  cic->add_option("--db", ci.db, "rigd database (rigd.sqlite); the calibration is recorded in it")
      ->required()
      ->check(CLI::ExistingFile);
  cic->add_option("--rig-file", ci.rig_file, "rig file with the board and the lenses (default config/rig.json)")
      ->check(CLI::ExistingFile);
  cic->add_option("--out", ci.out, "folder of intrinsics.json (default <the run's first capture folder>/intrinsics)");
  cic->add_option("--min-views", ci.options.min_views, "board photos a body needs")->capture_default_str();
  cic->add_option("--max-view-rms-px", ci.options.max_view_rms_px, "a photo reprojecting worse than this is dropped")
      ->capture_default_str();
  cic->add_option("--max-rms-px", ci.options.max_rms_px, "refuse a body whose fit is worse than this")
      ->capture_default_str();
  cic->add_option("--max-focal-deviation", ci.options.max_focal_deviation,
                  "refuse a body whose focal length is further than this fraction from its lens's")
      ->capture_default_str();
  cic->add_option("--threads", ci.options.threads, "bodies calibrated at once (0 = all cores)");
  const std::map<std::string, IntrinsicsOptions::Model> intrinsic_models{
      {"focal-k1", IntrinsicsOptions::Model::kFocalK1}, {"full", IntrinsicsOptions::Model::kFull}};
  cic->add_option("--model", ci.options.model,
                  "fitted parameters: focal-k1 (focal length and k1; principal point at the centre) or full "
                  "(also cx, cy, k2, p1, p2) for photos that resolve them")
      ->transform(CLI::CheckedTransformer(intrinsic_models, CLI::ignore_case))
      ->default_str("focal-k1");
  const std::map<std::string, IntrinsicsOptions::BoardShape> board_shapes{
      {"bent", IntrinsicsOptions::BoardShape::kBent}, {"flat", IntrinsicsOptions::BoardShape::kFlat}};
  cic->add_option("--board-shape", ci.options.board_shape,
                  "bent: fit the board's surface (one for all bodies) with the intrinsics; flat: hold it flat as "
                  "printed")
      ->transform(CLI::CheckedTransformer(board_shapes, CLI::ignore_case))
      ->default_str("bent");
  SessionArgs se;
  auto* s = app.add_subcommand("session", "reconstruct every expression of a rigd session");
  add_mvs(s, &se.mvs);
  s->add_option("--db", se.db, "rigd database (rigd.sqlite)")->required()->check(CLI::ExistingFile);
  s->add_option("--session", se.session, "session id (default: the newest)");
  s->add_option("--scans", se.scans, "folder of <expression>.ply and <expression>.json landmarks (default: multi-view "
                                     "stereo of each capture's photos)");
  s->add_flag("--scans-from-sim-truth", se.scans_from_sim_truth, "simulated rig: each capture's truth/mesh_dense.ply");
  s->add_option("--landmark-model", se.landmark_model, "automatic landmarks from each capture's photos with this model");
  s->add_flag("--oracle-landmarks", se.oracle_landmarks, "simulated rig: truth landmarks (ablation; recorded)");
  s->add_option("--calibration", se.calibration, "the rig's params.json (cameras matched by serial; default: the "
                                               "rig calibration `recon calibrate` made before the session)")
      ->check(CLI::ExistingFile);
  s->add_flag("--calibration-from-sim-truth", se.calibration_from_sim_truth, "simulated rig: each capture's truth/params.json (ablation; recorded)");
  s->add_option("--dpmap-size", se.dpmap_size, "displacement map texels per side")->capture_default_str();
  s->add_option("--dpmap-scale-mm", se.dpmap_scale_mm, "displacement map: widest detail kept (mm)")->capture_default_str();
  add_shape_options(s, &se.model_field_mm, &se.expression_field_mm, &se.reference_field_mm, &se.reference_follow_mm);
  s->add_option("--observe-views", se.observe_views,
                "MVS scans: a face vertex fewer of the session's cameras see (facing them, not hidden by the face "
                "itself) gives registration no data, the scan's surface there being a hole's fill; -1 = as many as "
                "the MVS fusion needs per point (3), 0 = off")
      ->check(CLI::Range(-1, 1000))
      ->capture_default_str();
  s->add_option("--expression-basis", se.expression_basis, basis_help)->transform(CLI::CheckedTransformer(bases));
  s->add_option("--texture-size", se.texture_size, "texture map texels per side")->capture_default_str();
  bool se_raw = false;
  s->add_flag("--no-exposure-compensation", se_raw, "texture maps: blend the photos without per-camera gains");
  bool no_rig = false;
  s->add_flag("--no-rig", no_rig, "skip the last stage (rigging the subject's 52 blendshapes)");
  bool no_resume = false;
  s->add_flag("--no-resume", no_resume,
              "run every stage (default: skip a stage whose outputs exist with the checksums recorded for the same "
              "inputs in <out>/<expression>/stages.json)");
  bool no_record_scans = false;
  s->add_flag("--no-record-scans", no_record_scans,
              "do not record each capture's raw scan in the database's raw_scans table (the one write recon "
              "session makes there)");
  s->add_option("--model-dir", se.model_dir, "after rigging, add the subject to this bilinear model folder");
  s->add_option("--identity-rank", se.identity_rank, "the model's identity rank")->capture_default_str();
  s->add_option("--out", se.out, "output folder")->required();
  add_common(s);

  EvalArgs ev;
  auto* e =
      app.add_subcommand("eval", "accuracy against the simulated rig's ground truth (TU mesh vs truth mesh_base)");
  e->add_option("--session-out", ev.session_out, "a `recon session --out` folder")->check(CLI::ExistingDirectory);
  e->add_option("--db", ev.db, "the rigd database the session came from")->check(CLI::ExistingFile);
  e->add_option("--tu", ev.tu, "one TU mesh (instead of a session)")->check(CLI::ExistingFile);
  e->add_option("--truth", ev.truth, "its truth mesh (hw_sim truth/mesh_base.obj)")->check(CLI::ExistingFile);
  e->add_option("--max-face-mean-mm", ev.max_face_mean_mm, "bar: mean error over the face region")
      ->capture_default_str();
  e->add_option("--max-landmark-mm", ev.max_landmark_mm, "bar: every landmark vertex")->capture_default_str();
  e->add_option("--scan", ev.scan, "the TU mesh's raw scan (mm, in the truth's frame): scored against the dense truth mesh beside --truth")
      ->check(CLI::ExistingFile);
  bool no_scans = false;
  e->add_flag("--no-scans", no_scans, "do not score the raw scans against the dense truth");
  e->add_flag("--check", ev.check, "exit non-zero when any expression or raw scan is outside the bars");
  e->add_option("--out", ev.out, "report JSON (default <session-out>/eval.json)");
  add_common(e);

  RigArgs rg;
  bool no_obj = false;
  auto* rgc = app.add_subcommand("rig", "a subject's 52 blendshapes from its session's TU meshes (example-based rigging)");
  rgc->add_option("--session-out", rg.session_out, "a `recon session --out` folder (session.json, <expression>/tu.obj)")
      ->required()
      ->check(CLI::ExistingDirectory);
  rgc->add_option("--subject", rg.subject, "subject id (default: session.json's)");
  rgc->add_flag("--allow-missing", rg.allow_missing, "rig from the expressions there when some of the 20 are missing");
  rgc->add_option("--iterations", rg.rig.iterations, "weight / blendshape alternations")->capture_default_str();
  rgc->add_option("--beta", rg.rig.beta, "blendshape prior weight (towards the generic shapes carried onto the subject)")
      ->capture_default_str();
  rgc->add_option("--beta-floor", rg.rig.beta_floor, "the blendshape prior weight is not scheduled below this")
      ->capture_default_str();
  rgc->add_option("--gamma-mm2", rg.rig.gamma_mm2, "weight prior (towards the protocol's weights), mm^2")->capture_default_str();
  rgc->add_option("--stable-max-mm", rg.rig.stable_max_mm, "alignment: vertices no generic shape moves more than this")
      ->capture_default_str();
  const std::map<std::string, RigPrior> priors{
      {"best", RigPrior::kBest}, {"transfer", RigPrior::kTransfer}, {"additive", RigPrior::kAdditive}};
  rgc->add_option("--prior", rg.rig.prior,
                  "the generic shapes the blendshapes are regularised towards: carried onto the subject by "
                  "deformation transfer, added as offsets, or best (the one that reproduces the captures better)")
      ->transform(CLI::CheckedTransformer(priors))
      ->default_str("best");
  rgc->add_flag("--no-obj", no_obj, "do not write the 52 shapes as OBJ files");
  rgc->add_option("--out", rg.out, "rig file (default <session-out>/rig/rig.frrig; rig.json beside)");
  add_common(rgc);

  ModelArgs md;
  auto* mdc = app.add_subcommand("model", "the bilinear model: versions in a folder, updated as subjects are rigged");
  mdc->require_subcommand(1);
  auto add_model = [&](CLI::App* c) {
    c->add_option("--model-dir", md.model_dir, "model folder (versions v0001.frbm ..., models.sqlite)")->required();
    c->add_option("--identity-rank", md.model.identity_rank, "identity components kept (e.g. 50 or 300)")->capture_default_str();
    c->add_option("--colour-rank", md.model.colour_rank,
                  "skin-colour components kept (the subjects with a neutral texture, less one, at most)")
        ->capture_default_str();
    add_common(c);
  };
  auto* mu = mdc->add_subcommand("update", "add subjects' rigs to the current model (a new version)");
  add_model(mu);
  mu->add_option("--rig", md.rigs, "rig files of the new subjects (`recon rig`)")->required()->check(CLI::ExistingFile);
  auto* mr = mdc->add_subcommand("rebuild", "a new version from scratch (default: the current version's subjects)");
  add_model(mr);
  mr->add_option("--rig", md.rigs, "rig files of every subject (default: the current version's)")->check(CLI::ExistingFile);
  auto* mi = mdc->add_subcommand("info", "the versions and their subjects, as JSON");
  mi->add_option("--model-dir", md.model_dir, "model folder")->required()->check(CLI::ExistingDirectory);
  auto* mf = mdc->add_subcommand("fit", "fit the current model to a TU mesh (identity, expression, pose)");
  add_model(mf);
  mf->add_option("--tu", md.tu, "TU mesh (template topology)")->required()->check(CLI::ExistingFile);
  mf->add_option("--fit-rank", md.fit.identity_rank, "identity components used (0 = all of the model's)")->capture_default_str();
  mf->add_option("--prior-mm2", md.fit.prior_mm2, "identity prior weight (mm^2)")->capture_default_str();
  mf->add_option("--out", md.out, "report JSON; the fitted mesh goes to <stem>.obj");

  ExportArgs ex;
  auto* exc = app.add_subcommand("export", "FaceScape-format exports (the toolkit's .npz, the TU layout)");
  exc->add_option("--model-dir", ex.model_dir, "model folder (its current version is exported)")->required()->check(CLI::ExistingDirectory);
  exc->add_option("--session-out", ex.session_outs, "`recon session --out` folders whose TU meshes to export");
  exc->add_flag("--with-personal", ex.with_personal, "gender and age in the info list (default: left out)");
  exc->add_flag("--with-photos", ex.with_photos,
                "the multi-view layout too: each session's photos and cameras (faces: default left out; needs --db)");
  exc->add_option("--db", ex.db, "rigd database (for --with-personal and --with-photos)")->check(CLI::ExistingFile);
  exc->add_option("--out", ex.out, "output folder")->required();
  add_common(exc);

  CLI11_PARSE(app, argc, argv);
  facerig::Status st;
  if (*r) {
    if (!oracle.empty()) {
      reg.landmarks = oracle;
      reg.landmarks_are_oracle = true;
    }
    reg.common = common;
    st = RunRegister(reg);
  } else if (*d) {
    st = RunDpmap(dp);
  } else if (*b) {
    st = RunRebuild(rb);
  } else if (*t) {
    tx.exposure_compensation = !tx_raw;
    st = RunTexture(tx);
  } else if (*tr) {
    tl.mirror = !tl_no_mirror;
    st = RunTrainLandmarks(tl);
  } else if (*lmc) {
    st = RunLandmarks(la);
  } else if (*mvc) {
    st = RunMvsCommand(mv);
  } else if (*cac) {
    if (ca.options.threads == 0) ca.options.threads = common.threads;
    st = RunCalibrate(ca);
  } else if (*cic) {
    if (ci.options.threads == 0) ci.options.threads = common.threads;
    st = RunCalibrateIntrinsics(ci);
  } else if (*s) {
    se.common = common;
    se.rig = !no_rig;
    se.resume = !no_resume;
    se.record_scans = !no_record_scans;
    se.texture_exposure_compensation = !se_raw;
    st = RunSession(se);
  } else if (*e) {
    ev.common = common;
    ev.scans = !no_scans;
    st = RunEval(ev);
  } else if (*rgc) {
    rg.common = common;
    rg.write_obj = !no_obj;
    auto out = RunRig(rg);
    if (!out.ok()) st = out.error();
  } else if (*mdc) {
    md.common = common;
    md.action = *mu ? ModelAction::kUpdate : *mr ? ModelAction::kRebuild : *mf ? ModelAction::kFit : ModelAction::kInfo;
    st = RunModel(md);
  } else if (*exc) {
    ex.common = common;
    st = RunExport(ex);
  }
  if (!st.ok()) {
    std::fprintf(stderr, "recon: %s\n", st.error().ToString().c_str());
    return 1;
  }
  return 0;
}
