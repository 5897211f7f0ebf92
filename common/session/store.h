// The session library's records in SQLite (rigd writes them; recon opens them read-only): subjects,
// sessions, the expressions of each session's protocol, captures (one trigger each; takes and
// retakes), the images of every capture with their state, lag and rig calibrations, and an events /
// audit log. Thread-safe (one connection behind a mutex). Folder paths: layout.h.
//
// Image states:  expected -> on_camera -> downloaded -> verified
//                (terminal failures: missing, corrupt, failed)
// Capture status: firing -> downloading -> complete | flagged | failed
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>
#include <functional>

#include <nlohmann/json.hpp>

#include "common/base/result.h"
#include "common/db/sqlite.h"
#include "common/protocol/expression_protocol.h"
#include "common/session/capture_flag.h"

namespace facerig::session {

// The 20 FaceScape expressions, in capture order (common/protocol).
using ::facerig::FaceScapeProtocol;

// An image's state (images.state). expected -> on_camera -> downloaded -> verified; terminal failures
// missing, corrupt, failed.
enum class ImageState { kExpected, kOnCamera, kDownloaded, kVerified, kMissing, kCorrupt, kFailed };
// A capture's status (captures.status). firing -> downloading -> complete | flagged | failed.
enum class CaptureStatus { kFiring, kDownloading, kComplete, kFlagged, kFailed };
// A session expression's status (expressions.status): pending until a take is captured, then done (its
// latest take complete) or flagged (its latest take needs a retake).
enum class ExpressionStatus { kPending, kDone, kFlagged };

// What a calibration capture photographs (captures.target): the geometric target (a placement per
// capture, rigctl calibrate-rig) or the intrinsics board (a shot per capture, rigctl calibrate-intrinsics).
enum class TargetKind { kNone, kSphere, kBoard };
// Where a raw scan came from (raw_scans.source): recon's multi-view stereo of the capture's photos, a
// scan file the user gave, or the simulator's truth mesh (the named ablation).
enum class RawScanSource { kMvs, kFile, kSimTruth };

// The names SQLite, JSON and the console use ("on_camera", "complete", ...).
const char* ImageStateName(ImageState state);
const char* CaptureStatusName(CaptureStatus status);
std::optional<ImageState> ParseImageState(std::string_view name);
std::optional<CaptureStatus> ParseCaptureStatus(std::string_view name);
const char* ExpressionStatusName(ExpressionStatus status);
std::optional<ExpressionStatus> ParseExpressionStatus(std::string_view name);
const char* TargetKindName(TargetKind kind);
const char* RawScanSourceName(RawScanSource source);
std::optional<RawScanSource> ParseRawScanSource(std::string_view name);
std::optional<TargetKind> ParseTargetKind(std::string_view name);
// Whether an image is done with (verified, or failed for good): a restart resumes the others.
bool IsFinal(ImageState state);

// As JSON: the name (control replies, reports).
inline void to_json(nlohmann::json& j, ImageState state) { j = ImageStateName(state); }
inline void to_json(nlohmann::json& j, CaptureStatus status) { j = CaptureStatusName(status); }
inline void to_json(nlohmann::json& j, ExpressionStatus status) { j = ExpressionStatusName(status); }

struct SubjectInfo {
  int64_t id = 0;
  std::string code;               // pseudonymous id ("S0001"); never a name
  std::optional<int> age;
  std::string gender;             // optional
  std::string occupation;         // optional
  std::string consent_scope;      // what the subject agreed to ("research", "research+publication")
  std::string consent_at;         // when consent was recorded
  std::string created_at;
};

struct SessionInfo {
  int64_t id = 0;
  int64_t subject_id = 0;
  std::string subject_code;
  std::string name;               // "<subject>_<stamp>"
  std::string folder;             // absolute session folder
  std::string started_at;
  std::string closed_at;          // "" while open
};

struct ExpressionInfo {
  int64_t id = 0;
  int ordinal = 0;                // 1..20
  std::string name;
  ExpressionStatus status = ExpressionStatus::kPending;
  int takes = 0;
};

struct ImageRow {
  int64_t id = 0;
  int64_t capture_id = 0;
  int camera_index = 0;
  std::string serial;
  std::string position;
  int64_t planned_release_ns = 0;
  int64_t fired_ns = 0;
  int64_t exposure_ns = 0;       // 0 = no feedback edge
  std::string card_folder, card_name;
  std::string path;               // absolute path of the downloaded file
  int64_t bytes = 0;
  std::string sha256;
  ImageState state = ImageState::kExpected;
  std::string error;
  bool card_deleted = false;      // its card file was deleted after verification (the name may recur)
  bool photo_owed = false;        // missing, but its body exposed: its next card file is this image's
};

struct CaptureRow {
  int64_t id = 0;
  int64_t expression_id = 0;      // 0 for calibration shots
  std::string expression;         // name ("" for calibration)
  std::string kind;               // subject | calibration
  int take = 1;
  std::string trigger_id;         // unique per trigger ("T20261213T100000-0001")
  int64_t t0_ns = 0;
  std::string wall_time;
  double spread_ms = -1;          // -1: not measured
  CaptureStatus status = CaptureStatus::kFiring;
  std::string flags;              // comma-separated reasons ("spread,missing:F03")
  std::string folder;             // absolute capture folder
  int64_t session_id = 0;
  std::string timing_flags;       // the trigger's verdict, stored before the download ("spread,late_release:F03")
  std::string sync = "shutter";   // shutter | flash_window
  double shutter_spread_ms = -1;  // range of the X-sync edges (the shutters' opening), -1: not measured
  int64_t flash_ns = 0;           // flash_window: when the strobe fired (CLOCK_MONOTONIC), 0: no flash
  double flash_window_ms = -1;    // flash_window: the measured window every shutter was open (-1: none)
  TargetKind target = TargetKind::kNone;  // what a calibration capture photographs
  int target_pose = -1;                   // its placement (kSphere) or shot (kBoard); -1: neither
};

// One geometric calibration of the rig (recon calibrate) from a run of target captures.
struct RigCalibrationRow {
  int64_t id = 0;
  std::string created_at;         // ISO 8601; "" = now
  int64_t first_capture_id = 0, last_capture_id = 0;
  std::string folder;             // params.json, colmap/, calibration.json
  int cameras = 0;                // cameras calibrated
  double median_reproj_px = 0;
  std::string scale_source;       // "target" | "nominal"
  int64_t previous_id = 0;        // the calibration it was compared with (0: none)
  int64_t intrinsics_id = 0;      // the intrinsic calibration its bodies held (0: the lenses' marked values)
  std::string moved;              // comma-separated positions found moved since `previous_id`
};
struct CameraGeometryRow {
  std::string serial, position;
  double reproj_px = 0;           // median reprojection error, px at the photos' scale
  int64_t observations = 0;
  double center_mm[3] = {0, 0, 0};
  double moved_mm = -1, moved_deg = -1;  // refitted pose change against the previous calibration (-1: none)
  double moved_image_px = -1;            // how far its photos moved against the previous calibration (-1: none)
  double moved_threshold_px = -1;        // the motion that names it moved
};

// One intrinsic calibration of the bodies (recon calibrate-intrinsics) from a run of board shots.
struct IntrinsicCalibrationRow {
  int64_t id = 0;
  std::string created_at;  // ISO 8601; "" = now
  int64_t first_capture_id = 0, last_capture_id = 0;
  std::string folder;  // intrinsics.json
  int cameras = 0;     // bodies calibrated
  double median_rms_px = 0;
};
struct CameraIntrinsicsRow {
  std::string serial, position;
  int width = 0, height = 0;              // the photos' size, px
  double fx = 0, fy = 0, cx = 0, cy = 0;  // px, corner convention (common/camera/camera_model.h)
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;
  int views = 0;      // board photos used
  double rms_px = 0;  // their RMS reprojection error
};

// The raw scan a capture was reconstructed from (recon session; Store::RecordRawScan).
struct RawScanRow {
  int64_t id = 0;
  int64_t capture_id = 0;
  std::string created_at;  // ISO 8601; "" = now
  RawScanSource source = RawScanSource::kMvs;
  int64_t calibration_id = 0;  // rig_calibrations.id of the cameras it was made with (0: a file's or the sim's)
  std::string path;            // absolute path of the PLY
  std::string sha256;          // of the file
  int64_t bytes = 0;
  int64_t vertices = 0, faces = 0;
  double area_mm2 = 0;              // surface area
  double extent_mm[3] = {0, 0, 0};  // bounding box size, mm (x, y, z of the calibration's world frame)
  int64_t fused_points = 0;         // kMvs: points of colmap stereo_fusion
  int poisson_depth = 0;            // kMvs: the octree depth meshed at
  double footprint_mm = 0;          // kMvs: the finest tenth of the views' pixel footprint at the scan
  double seconds = 0;               // kMvs: the multi-view stereo's wall time
  std::string recon_version;
};

// What the trigger measured about one capture (Store::RecordFired).
struct CaptureTiming {
  double spread_ms = -1;          // the capture's effective exposure spread
  std::string flags;              // timing flags, comma-separated
  std::string sync = "shutter";
  double shutter_spread_ms = -1;
  int64_t flash_ns = 0;
  double flash_window_ms = -1;
};

// One body's release and exposure in a fired capture (Store::RecordFired).
struct ImageTiming {
  int64_t image_id = 0;
  int64_t planned_ns = 0, fired_ns = 0, exposure_ns = 0;  // CLOCK_MONOTONIC; 0 = did not happen
};

// A capture's status from its images and all its flags (timing and download), the one rule capture and
// a restart's resume both use: `failed` when no image was verified, `flagged` when an image is not
// verified or a flag is a defect, else `complete`.
CaptureStatus DeriveCaptureStatus(int verified, int total, const std::vector<std::string>& flags);
// An expression's status from its latest take's: done when complete, else flagged (a retake is due).
inline ExpressionStatus ExpressionStatusOf(CaptureStatus latest_take) {
  return latest_take == CaptureStatus::kComplete ? ExpressionStatus::kDone : ExpressionStatus::kFlagged;
}
// "a,b" <-> {"a", "b"} (the captures' flag columns).
std::vector<std::string> SplitFlags(const std::string& csv);
std::string JoinFlags(const std::vector<std::string>& flags);

class Store {
 public:
  static Result<std::unique_ptr<Store>> Open(const std::filesystem::path& db_path);
  // An existing database for reading only (what recon opens: it never migrates or writes rigd's
  // database, except `recon calibrate`, which records a calibration through Open). A database of an
  // older schema (rigd not started since an upgrade) or a newer one (an older facerig) is refused
  // with what to do; every write through the result fails.
  static Result<std::unique_ptr<Store>> OpenReadOnly(const std::filesystem::path& db_path);

  // Subjects
  Result<SubjectInfo> AddSubject(const SubjectInfo& s);
  Result<std::vector<SubjectInfo>> ListSubjects();
  Result<SubjectInfo> FindSubject(const std::string& code);

  // Sessions: one open at a time.
  Result<SessionInfo> StartSession(const std::string& subject_code, const std::filesystem::path& root,
                                   const std::vector<std::string>& protocol);
  Status CloseSession(int64_t session_id);
  Result<std::optional<SessionInfo>> OpenSession();
  Result<SessionInfo> GetSession(int64_t id);
  Result<std::vector<ExpressionInfo>> Expressions(int64_t session_id);
  Status SetExpressionStatus(int64_t expression_id, ExpressionStatus status);

  // Captures and images. CreateCapture writes the capture and one `expected` image per camera at once.
  Result<int64_t> CreateCapture(CaptureRow capture, const std::vector<ImageRow>& images);
  Result<CaptureRow> GetCapture(int64_t id);
  Result<std::vector<CaptureRow>> CapturesOfSession(int64_t session_id);
  Status FinishCapture(int64_t capture_id, CaptureStatus status, double spread_ms, const std::string& flags);
  Status SetCaptureStatus(int64_t capture_id, CaptureStatus status);
  // The trigger's verdict (spread, flags, flash) and every body's release and exposure, with the capture
  // moved to `downloading`, in one transaction before the download starts: a restart's resume finds
  // either all of it or a capture still `firing`, never half.
  Status RecordFired(int64_t capture_id, const CaptureTiming& timing, const std::vector<ImageTiming>& images);
  Result<std::vector<ImageRow>> ImagesOf(int64_t capture_id);
  Status SetCaptureT0(int64_t capture_id, int64_t t0_ns);
  Status SetImageOnCamera(int64_t image_id, const std::string& folder, const std::string& name);
  // The image's copy on disk (path, size, checksum) in `state`: downloaded (written, not yet verified) or
  // verified (read back and compared before this one write).
  Status SetImageDownloaded(int64_t image_id, const std::string& path, int64_t bytes, const std::string& sha256,
                            ImageState state = ImageState::kDownloaded, const std::string& error = "");
  Status SetImageState(int64_t image_id, ImageState state, const std::string& error = "");
  // Images not yet in a terminal state, oldest capture first (what a restart resumes).
  Result<std::vector<ImageRow>> UnfinishedImages();
  // Images whose photo may still be on their body's card although the download gave them up: `missing`
  // and owed (the body exposed; the photo had not come within capture.file_timeout_ms), with no card
  // file, and no later image of the same body holding one (a body writes its photos in the order it
  // takes them, so its next card file is theirs). Oldest first.
  Result<std::vector<ImageRow>> LateFileCandidates();
  // `missing` with its error; `photo_owed`: the body exposed, so its next card file is this image's.
  Status SetImageMissing(int64_t image_id, const std::string& error, bool photo_owed);
  // The owed photo is not coming (given up after download.late_photo_s, or not on the card at a restart).
  Status ClearPhotoOwed(int64_t image_id);
  // Captures still `firing` or `downloading` (a restart finishes them, even when every image is final:
  // rigd can die between the last image and the capture's status).
  Result<std::vector<int64_t>> UnfinishedCaptures();
  // The image's card file is deleted from the card (after verification).
  Status SetImageCardDeleted(int64_t image_id);
  // Card files on this body's card claimed by an image (so a resume never takes one twice); a deleted
  // file claims nothing.
  Result<std::vector<std::string>> ClaimedCardFiles(const std::string& serial);
  Result<int64_t> CountImages(ImageState state);

  // Lag calibrations: serial -> (lag ms, stddev ms, samples).
  struct Lag {
    double lag_ms = 0;
    double stddev_ms = 0;
    int samples = 0;
  };
  Result<int64_t> SaveCalibration(int shots, const std::map<std::string, Lag>& lags);
  // The newest calibration (empty map if none) and its id.
  Result<std::pair<int64_t, std::map<std::string, Lag>>> LatestCalibration();

  // Geometric calibration. The newest run of target captures (the newest placement 0 and those after it).
  // ... of the target (placements) or of the board (shots).
  Result<std::vector<CaptureRow>> LatestTargetRun(TargetKind kind = TargetKind::kSphere);
  // One calibration and its cameras, in one transaction.
  Result<int64_t> SaveRigCalibration(const RigCalibrationRow& c, const std::vector<CameraGeometryRow>& cameras);
  // The calibration from the newest target photos taken before capture `before_capture_id` (0 = the
  // newest of all); nullopt if none.
  Result<std::optional<RigCalibrationRow>> LatestRigCalibration(int64_t before_capture_id = 0);
  // One intrinsic calibration and its bodies, in one transaction; the newest (nullopt if none) with them.
  Result<int64_t> SaveIntrinsicCalibration(const IntrinsicCalibrationRow& c,
                                           const std::vector<CameraIntrinsicsRow>& cams);
  Result<std::optional<std::pair<IntrinsicCalibrationRow, std::vector<CameraIntrinsicsRow>>>>
  LatestIntrinsicCalibration();

  // Raw scans. Records `r` for its capture; the same capture and checksum again updates that row.
  // Returns the row's id.
  Result<int64_t> RecordRawScan(const RawScanRow& r);
  // A capture's raw scans, newest first.
  Result<std::vector<RawScanRow>> RawScansOf(int64_t capture_id);

  // Events / audit log.
  void LogEvent(const std::string& kind, const std::string& camera, int64_t capture_id, const std::string& message);
  struct EventRow {
    int64_t id;
    std::string at, kind, camera;
    int64_t capture_id;
    std::string message;
  };
  Result<std::vector<EventRow>> RecentEvents(int limit);

  Result<std::string> IntegrityCheck();

 private:
  explicit Store(Database db) : db_(std::move(db)) {}
  Result<std::vector<ImageRow>> QueryImages(const char* sql, const std::function<void(Statement&)>& bind);
  std::mutex mu_;
  Database db_;
};

}  // namespace facerig::session
