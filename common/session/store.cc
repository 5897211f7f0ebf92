#include "common/session/store.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "common/base/log.h"
#include "common/base/time.h"
#include "common/fs/names.h"
#include "common/session/layout.h"

namespace facerig::session {

namespace {

const std::vector<Migration>& Migrations() {
  static const std::vector<Migration> m = {
      {1, R"sql(
CREATE TABLE subjects(
  id INTEGER PRIMARY KEY,
  code TEXT NOT NULL UNIQUE,
  age INTEGER CHECK (age IS NULL OR (age >= 0 AND age < 150)),
  gender TEXT NOT NULL DEFAULT '',
  occupation TEXT NOT NULL DEFAULT '',
  consent_scope TEXT NOT NULL,
  consent_at TEXT NOT NULL,
  created_at TEXT NOT NULL);
CREATE TABLE lag_calibrations(
  id INTEGER PRIMARY KEY,
  created_at TEXT NOT NULL,
  shots INTEGER NOT NULL);
CREATE TABLE camera_lags(
  calibration_id INTEGER NOT NULL REFERENCES lag_calibrations(id),
  serial TEXT NOT NULL,
  lag_ms REAL NOT NULL,
  stddev_ms REAL NOT NULL,
  samples INTEGER NOT NULL,
  PRIMARY KEY (calibration_id, serial));
CREATE TABLE sessions(
  id INTEGER PRIMARY KEY,
  subject_id INTEGER NOT NULL REFERENCES subjects(id),
  name TEXT NOT NULL UNIQUE,
  folder TEXT NOT NULL,
  started_at TEXT NOT NULL,
  closed_at TEXT NOT NULL DEFAULT '');
CREATE TABLE expressions(
  id INTEGER PRIMARY KEY,
  session_id INTEGER NOT NULL REFERENCES sessions(id),
  ordinal INTEGER NOT NULL,
  name TEXT NOT NULL,
  status TEXT NOT NULL DEFAULT 'pending' CHECK (status IN ('pending','done','flagged')),
  UNIQUE (session_id, ordinal), UNIQUE (session_id, name));
CREATE TABLE captures(
  id INTEGER PRIMARY KEY,
  session_id INTEGER REFERENCES sessions(id),
  expression_id INTEGER REFERENCES expressions(id),
  kind TEXT NOT NULL CHECK (kind IN ('subject','calibration')),
  take INTEGER NOT NULL,
  trigger_id TEXT NOT NULL UNIQUE,
  t0_ns INTEGER NOT NULL,
  wall_time TEXT NOT NULL,
  spread_ms REAL NOT NULL DEFAULT -1,
  status TEXT NOT NULL CHECK (status IN ('firing','downloading','complete','flagged','failed')),
  flags TEXT NOT NULL DEFAULT '',
  folder TEXT NOT NULL DEFAULT '');
CREATE TABLE images(
  id INTEGER PRIMARY KEY,
  capture_id INTEGER NOT NULL REFERENCES captures(id),
  camera_index INTEGER NOT NULL,
  serial TEXT NOT NULL,
  position TEXT NOT NULL,
  planned_release_ns INTEGER NOT NULL DEFAULT 0,
  fired_ns INTEGER NOT NULL DEFAULT 0,
  exposure_ns INTEGER NOT NULL DEFAULT 0,
  card_folder TEXT NOT NULL DEFAULT '',
  card_name TEXT NOT NULL DEFAULT '',
  path TEXT NOT NULL DEFAULT '',
  bytes INTEGER NOT NULL DEFAULT 0,
  sha256 TEXT NOT NULL DEFAULT '',
  state TEXT NOT NULL CHECK (state IN ('expected','on_camera','downloaded','verified','missing','corrupt','failed')),
  error TEXT NOT NULL DEFAULT '',
  updated_at TEXT NOT NULL,
  UNIQUE (capture_id, serial));
CREATE INDEX images_state ON images(state);
CREATE INDEX images_card ON images(serial, card_name);
CREATE TABLE events(
  id INTEGER PRIMARY KEY,
  at TEXT NOT NULL,
  kind TEXT NOT NULL,
  camera TEXT NOT NULL DEFAULT '',
  capture_id INTEGER NOT NULL DEFAULT 0,
  message TEXT NOT NULL);
)sql"},
      // The capture's timing verdict, written when the trigger is done and before the download, so that a
      // crash mid-download cannot lose it; and how the capture was synchronised.
      {2, R"sql(
ALTER TABLE captures ADD COLUMN timing_flags TEXT NOT NULL DEFAULT '';
ALTER TABLE captures ADD COLUMN sync TEXT NOT NULL DEFAULT 'shutter' CHECK (sync IN ('shutter','flash_window'));
ALTER TABLE captures ADD COLUMN shutter_spread_ms REAL NOT NULL DEFAULT -1;
ALTER TABLE captures ADD COLUMN flash_ns INTEGER NOT NULL DEFAULT 0;
ALTER TABLE captures ADD COLUMN flash_window_ms REAL NOT NULL DEFAULT -1;
)sql"},
      // Geometric calibration: captures of the rig's calibration target (target_pose >= 0), and what
      // recon calibrate measured from them (per camera: reprojection error, pose, movement since the
      // calibration before).
      {3, R"sql(
ALTER TABLE captures ADD COLUMN target_pose INTEGER NOT NULL DEFAULT -1;
CREATE TABLE rig_calibrations(
  id INTEGER PRIMARY KEY,
  created_at TEXT NOT NULL,
  first_capture_id INTEGER NOT NULL REFERENCES captures(id),
  last_capture_id INTEGER NOT NULL REFERENCES captures(id),
  folder TEXT NOT NULL,
  cameras INTEGER NOT NULL,
  median_reproj_px REAL NOT NULL,
  scale_source TEXT NOT NULL,
  previous_id INTEGER NOT NULL DEFAULT 0,
  moved TEXT NOT NULL DEFAULT '');
CREATE TABLE camera_geometry(
  calibration_id INTEGER NOT NULL REFERENCES rig_calibrations(id),
  serial TEXT NOT NULL,
  position TEXT NOT NULL,
  reproj_px REAL NOT NULL,
  observations INTEGER NOT NULL,
  center_x REAL NOT NULL, center_y REAL NOT NULL, center_z REAL NOT NULL,
  moved_mm REAL NOT NULL DEFAULT -1,
  moved_deg REAL NOT NULL DEFAULT -1,
  PRIMARY KEY (calibration_id, serial));
)sql"},
      // A verified image's card file deleted from the card: its name may come back (a body's numbering
      // restarts on an empty card, or wraps after 9999), so it no longer claims that name.
      {4, R"sql(
ALTER TABLE images ADD COLUMN card_deleted INTEGER NOT NULL DEFAULT 0;
)sql"},
      // Intrinsic calibration: what a calibration capture photographs (target: the sphere's placements
      // so far, now also the intrinsics board's shots, target_pose = shot), and each body's intrinsics
      // recon calibrate-intrinsics found in them.
      {5, R"sql(
ALTER TABLE captures ADD COLUMN target TEXT NOT NULL DEFAULT 'none' CHECK (target IN ('none','sphere','board'));
UPDATE captures SET target = 'sphere' WHERE target_pose >= 0;
ALTER TABLE rig_calibrations ADD COLUMN intrinsics_id INTEGER NOT NULL DEFAULT 0;
CREATE TABLE intrinsic_calibrations(
  id INTEGER PRIMARY KEY,
  created_at TEXT NOT NULL,
  first_capture_id INTEGER NOT NULL REFERENCES captures(id),
  last_capture_id INTEGER NOT NULL REFERENCES captures(id),
  folder TEXT NOT NULL,
  cameras INTEGER NOT NULL,
  median_rms_px REAL NOT NULL);
CREATE TABLE camera_intrinsics(
  calibration_id INTEGER NOT NULL REFERENCES intrinsic_calibrations(id),
  serial TEXT NOT NULL,
  position TEXT NOT NULL,
  width INTEGER NOT NULL CHECK (width > 0),
  height INTEGER NOT NULL CHECK (height > 0),
  fx REAL NOT NULL CHECK (fx > 0), fy REAL NOT NULL CHECK (fy > 0), cx REAL NOT NULL, cy REAL NOT NULL,
  k1 REAL NOT NULL, k2 REAL NOT NULL, p1 REAL NOT NULL, p2 REAL NOT NULL,
  views INTEGER NOT NULL,
  rms_px REAL NOT NULL,
  PRIMARY KEY (calibration_id, serial));
)sql"},
      // A missing image whose body exposed (an X-sync edge) but whose photo had not come when its download
      // gave up: the body's next card file is its photo (rigd/download/downloader.h, "Late photos").
      {6, R"sql(
ALTER TABLE images ADD COLUMN photo_owed INTEGER NOT NULL DEFAULT 0;
)sql"},
      // The raw scan recon reconstructed a capture from (recon session): where it is, its checksum,
      // the cameras it came from and its statistics. One row per capture and scan content.
      {7, R"sql(
CREATE TABLE raw_scans(
  id INTEGER PRIMARY KEY,
  capture_id INTEGER NOT NULL REFERENCES captures(id),
  created_at TEXT NOT NULL,
  source TEXT NOT NULL CHECK (source IN ('mvs','file','sim_truth')),
  calibration_id INTEGER NOT NULL DEFAULT 0,
  path TEXT NOT NULL,
  sha256 TEXT NOT NULL,
  bytes INTEGER NOT NULL,
  vertices INTEGER NOT NULL,
  faces INTEGER NOT NULL,
  area_mm2 REAL NOT NULL,
  extent_x_mm REAL NOT NULL, extent_y_mm REAL NOT NULL, extent_z_mm REAL NOT NULL,
  fused_points INTEGER NOT NULL DEFAULT 0,
  poisson_depth INTEGER NOT NULL DEFAULT 0,
  footprint_mm REAL NOT NULL DEFAULT 0,
  seconds REAL NOT NULL DEFAULT 0,
  recon_version TEXT NOT NULL DEFAULT '',
  UNIQUE (capture_id, sha256));
)sql"},
      // What decides that a camera moved (recon/calib/camera_check.h): how far its photos moved against
      // the previous calibration, and the motion that names it (px at the photos' scale; -1: not checked).
      // moved_mm / moved_deg hold the refitted pose change, which can be poorly determined.
      {8, R"sql(
ALTER TABLE camera_geometry ADD COLUMN moved_image_px REAL NOT NULL DEFAULT -1;
ALTER TABLE camera_geometry ADD COLUMN moved_threshold_px REAL NOT NULL DEFAULT -1;
)sql"},
  };
  return m;
}

constexpr const char* kImageCols =
    "id, capture_id, camera_index, serial, position, planned_release_ns, fired_ns, exposure_ns, card_folder, "
    "card_name, path, bytes, sha256, state, error, card_deleted, photo_owed";

ImageRow ReadImage(const Statement& s) {
  ImageRow r;
  r.id = s.ColumnInt(0);
  r.capture_id = s.ColumnInt(1);
  r.camera_index = static_cast<int>(s.ColumnInt(2));
  r.serial = s.ColumnText(3);
  r.position = s.ColumnText(4);
  r.planned_release_ns = s.ColumnInt(5);
  r.fired_ns = s.ColumnInt(6);
  r.exposure_ns = s.ColumnInt(7);
  r.card_folder = s.ColumnText(8);
  r.card_name = s.ColumnText(9);
  r.path = s.ColumnText(10);
  r.bytes = s.ColumnInt(11);
  r.sha256 = s.ColumnText(12);
  r.state = ParseImageState(s.ColumnText(13)).value_or(ImageState::kFailed);  // CHECK keeps it one of them
  r.error = s.ColumnText(14);
  r.card_deleted = s.ColumnInt(15) != 0;
  r.photo_owed = s.ColumnInt(16) != 0;
  return r;
}

constexpr const char* kCaptureCols =
    "c.id, c.expression_id, COALESCE(e.name,''), c.kind, c.take, c.trigger_id, c.t0_ns, c.wall_time, c.spread_ms, "
    "c.status, c.flags, c.folder, COALESCE(c.session_id,0), c.timing_flags, c.sync, c.shutter_spread_ms, c.flash_ns, "
    "c.flash_window_ms, c.target_pose, c.target";

CaptureRow ReadCapture(const Statement& s) {
  CaptureRow c;
  c.id = s.ColumnInt(0);
  c.expression_id = s.ColumnInt(1);
  c.expression = s.ColumnText(2);
  c.kind = s.ColumnText(3);
  c.take = static_cast<int>(s.ColumnInt(4));
  c.trigger_id = s.ColumnText(5);
  c.t0_ns = s.ColumnInt(6);
  c.wall_time = s.ColumnText(7);
  c.spread_ms = s.ColumnDouble(8);
  c.status = ParseCaptureStatus(s.ColumnText(9)).value_or(CaptureStatus::kFailed);
  c.flags = s.ColumnText(10);
  c.folder = s.ColumnText(11);
  c.session_id = s.ColumnInt(12);
  c.timing_flags = s.ColumnText(13);
  c.sync = s.ColumnText(14);
  c.shutter_spread_ms = s.ColumnDouble(15);
  c.flash_ns = s.ColumnInt(16);
  c.flash_window_ms = s.ColumnDouble(17);
  c.target_pose = static_cast<int>(s.ColumnInt(18));
  c.target = ParseTargetKind(s.ColumnText(19)).value_or(TargetKind::kNone);  // CHECK keeps it one of them
  return c;
}

SessionInfo ReadSession(const Statement& s) {
  return SessionInfo{s.ColumnInt(0), s.ColumnInt(1), s.ColumnText(2), s.ColumnText(3),
                     s.ColumnText(4), s.ColumnText(5), s.ColumnText(6)};
}
constexpr const char* kSessionSelect =
    "SELECT s.id, s.subject_id, sub.code, s.name, s.folder, s.started_at, s.closed_at FROM sessions s "
    "JOIN subjects sub ON sub.id = s.subject_id ";

}  // namespace

Result<std::unique_ptr<Store>> Store::Open(const std::filesystem::path& db_path) {
  FR_ASSIGN_OR_RETURN(Database db, Database::Open(db_path));
  FR_RETURN_IF_ERROR(db.Migrate(Migrations()));
  return std::unique_ptr<Store>(new Store(std::move(db)));
}

Result<std::unique_ptr<Store>> Store::OpenReadOnly(const std::filesystem::path& db_path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(db_path, ec)) {
    return MakeError(ErrorCode::kNotFound, fmt::format("no rigd database at {}", db_path.string()));
  }
  Database::Options o;
  o.read_only = true;
  FR_ASSIGN_OR_RETURN(Database db, Database::Open(db_path, o));
  auto version = db.SchemaVersion();
  if (!version.ok()) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("{} is not a rigd database (it has no schema_version table)", db_path.string()));
  }
  const int latest = Migrations().back().version;
  if (*version > latest) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("{}: schema version {} is newer than this facerig's {}; upgrade facerig",
                                 db_path.string(), *version, latest));
  }
  if (*version < latest) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("{}: schema version {} is older than this facerig's {}; start rigd on it once (it "
                                 "migrates the database), then read it",
                                 db_path.string(), *version, latest));
  }
  return std::unique_ptr<Store>(new Store(std::move(db)));
}

Result<SubjectInfo> Store::AddSubject(const SubjectInfo& in) {
  FR_RETURN_IF_ERROR(CheckSafeName(in.code, "subject id"));
  if (in.consent_scope.empty()) {
    return MakeError(ErrorCode::kFailedPrecondition, "no consent recorded: give the consent scope the subject signed");
  }
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("INSERT INTO subjects(code, age, gender, occupation, consent_scope, "
                                                "consent_at, created_at) VALUES (?,?,?,?,?,?,?)"));
  SubjectInfo s = in;
  s.created_at = WallNowIso8601();
  if (s.consent_at.empty()) s.consent_at = s.created_at;
  st.Bind(1, s.code).Bind(2, s.age).Bind(3, s.gender).Bind(4, s.occupation).Bind(5, s.consent_scope);
  st.Bind(6, s.consent_at).Bind(7, s.created_at);
  Status r = st.Run();
  if (!r.ok()) {
    if (r.error().code == ErrorCode::kAlreadyExists || r.error().message.find("UNIQUE") != std::string::npos) {
      return MakeError(ErrorCode::kAlreadyExists, fmt::format("subject {} exists already", s.code));
    }
    return r.error();
  }
  s.id = db_.LastInsertId();
  return s;
}

Result<std::vector<SubjectInfo>> Store::ListSubjects() {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("SELECT id, code, age, gender, occupation, consent_scope, "
                                                "consent_at, created_at FROM subjects ORDER BY id"));
  std::vector<SubjectInfo> out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    SubjectInfo s;
    s.id = st.ColumnInt(0);
    s.code = st.ColumnText(1);
    if (!st.ColumnIsNull(2)) s.age = static_cast<int>(st.ColumnInt(2));
    s.gender = st.ColumnText(3);
    s.occupation = st.ColumnText(4);
    s.consent_scope = st.ColumnText(5);
    s.consent_at = st.ColumnText(6);
    s.created_at = st.ColumnText(7);
    out.push_back(s);
  }
  return out;
}

Result<SubjectInfo> Store::FindSubject(const std::string& code) {
  FR_ASSIGN_OR_RETURN(auto all, ListSubjects());
  for (auto& s : all) {
    if (s.code == code) return s;
  }
  return MakeError(ErrorCode::kNotFound, fmt::format("no subject {} (add it with: rigctl subject add {})", code, code));
}

Result<SessionInfo> Store::StartSession(const std::string& subject_code, const std::filesystem::path& root,
                                        const std::vector<std::string>& protocol) {
  FR_ASSIGN_OR_RETURN(SubjectInfo subj, FindSubject(subject_code));
  FR_ASSIGN_OR_RETURN(auto open, OpenSession());
  if (open) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("session {} is still open; close it first (rigctl session close)", open->name));
  }
  std::lock_guard lock(mu_);
  Transaction tx(db_);
  FR_RETURN_IF_ERROR(tx.begun());
  SessionInfo s;
  s.subject_id = subj.id;
  s.subject_code = subj.code;
  s.started_at = WallNowIso8601();
  s.name = fmt::format("{}_{}", subj.code, WallNowCompact());
  s.folder = Layout::SessionDir(root, subj.code, s.name).string();
  {
    // Two sessions of one subject in the same second get a suffix.
    FR_ASSIGN_OR_RETURN(Statement c, db_.Prepare("SELECT COUNT(*) FROM sessions WHERE name LIKE ?"));
    c.Bind(1, s.name + "%");
    FR_ASSIGN_OR_RETURN(bool row, c.Step());
    if (row && c.ColumnInt(0) > 0) {
      s.name += fmt::format("-{}", c.ColumnInt(0) + 1);
      s.folder = Layout::SessionDir(root, subj.code, s.name).string();
    }
  }
  FR_ASSIGN_OR_RETURN(Statement st,
                      db_.Prepare("INSERT INTO sessions(subject_id, name, folder, started_at) VALUES (?,?,?,?)"));
  st.Bind(1, s.subject_id).Bind(2, s.name).Bind(3, s.folder).Bind(4, s.started_at);
  FR_RETURN_IF_ERROR(st.Run());
  s.id = db_.LastInsertId();
  FR_ASSIGN_OR_RETURN(Statement ex, db_.Prepare("INSERT INTO expressions(session_id, ordinal, name) VALUES (?,?,?)"));
  for (size_t i = 0; i < protocol.size(); ++i) {
    ex.Reset();
    ex.Bind(1, s.id).Bind(2, static_cast<int64_t>(i + 1)).Bind(3, protocol[i]);
    FR_RETURN_IF_ERROR(ex.Run());
  }
  FR_RETURN_IF_ERROR(tx.Commit());
  return s;
}

Status Store::CloseSession(int64_t id) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("UPDATE sessions SET closed_at = ? WHERE id = ? AND closed_at = ''"));
  st.Bind(1, WallNowIso8601()).Bind(2, id);
  FR_RETURN_IF_ERROR(st.Run());
  if (db_.Changes() == 0) return MakeError(ErrorCode::kFailedPrecondition, "no such open session");
  return OkStatus();
}

Result<std::optional<SessionInfo>> Store::OpenSession() {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare(std::string(kSessionSelect) +
                                                "WHERE s.closed_at = '' ORDER BY s.id DESC LIMIT 1"));
  FR_ASSIGN_OR_RETURN(bool row, st.Step());
  if (!row) return std::optional<SessionInfo>();
  return std::optional<SessionInfo>(ReadSession(st));
}

Result<SessionInfo> Store::GetSession(int64_t id) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare(std::string(kSessionSelect) + "WHERE s.id = ?"));
  st.Bind(1, id);
  FR_ASSIGN_OR_RETURN(bool row, st.Step());
  if (!row) return MakeError(ErrorCode::kNotFound, fmt::format("no session {}", id));
  return ReadSession(st);
}

Result<std::vector<ExpressionInfo>> Store::Expressions(int64_t session_id) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare(
      "SELECT e.id, e.ordinal, e.name, e.status, (SELECT COUNT(*) FROM captures c WHERE c.expression_id = e.id) "
      "FROM expressions e WHERE e.session_id = ? ORDER BY e.ordinal"));
  st.Bind(1, session_id);
  std::vector<ExpressionInfo> out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    auto status = ParseExpressionStatus(st.ColumnText(3));
    if (!status) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("expression {} has an unknown status '{}'", st.ColumnText(2),
                                                        st.ColumnText(3)));
    }
    out.push_back({st.ColumnInt(0), static_cast<int>(st.ColumnInt(1)), st.ColumnText(2), *status,
                   static_cast<int>(st.ColumnInt(4))});
  }
  return out;
}

Status Store::SetExpressionStatus(int64_t expression_id, ExpressionStatus status) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("UPDATE expressions SET status = ? WHERE id = ?"));
  st.Bind(1, std::string(ExpressionStatusName(status))).Bind(2, expression_id);
  return st.Run();
}

Result<int64_t> Store::CreateCapture(CaptureRow c, const std::vector<ImageRow>& images) {
  std::lock_guard lock(mu_);
  Transaction tx(db_);
  FR_RETURN_IF_ERROR(tx.begun());
  FR_ASSIGN_OR_RETURN(
      Statement st,
      db_.Prepare(
          "INSERT INTO captures(session_id, expression_id, kind, take, trigger_id, t0_ns, wall_time, status, folder, "
          "target_pose, target) VALUES (?,?,?,?,?,?,?,?,?,?,?)"));
  st.Bind(1, c.session_id ? std::optional<int64_t>(c.session_id) : std::nullopt);
  st.Bind(2, c.expression_id ? std::optional<int64_t>(c.expression_id) : std::nullopt);
  st.Bind(3, c.kind).Bind(4, c.take).Bind(5, c.trigger_id).Bind(6, c.t0_ns).Bind(7, c.wall_time);
  st.Bind(8, std::string(CaptureStatusName(c.status))).Bind(9, c.folder).Bind(10, static_cast<int64_t>(c.target_pose));
  st.Bind(11, std::string(TargetKindName(c.target)));
  FR_RETURN_IF_ERROR(st.Run());
  int64_t id = db_.LastInsertId();
  FR_ASSIGN_OR_RETURN(Statement im, db_.Prepare(
      "INSERT INTO images(capture_id, camera_index, serial, position, planned_release_ns, state, updated_at) "
      "VALUES (?,?,?,?,?,'expected',?)"));
  std::string now = WallNowIso8601();
  for (const ImageRow& r : images) {
    im.Reset();
    im.Bind(1, id).Bind(2, r.camera_index).Bind(3, r.serial).Bind(4, r.position).Bind(5, r.planned_release_ns);
    im.Bind(6, now);
    FR_RETURN_IF_ERROR(im.Run());
  }
  FR_RETURN_IF_ERROR(tx.Commit());
  return id;
}

Result<CaptureRow> Store::GetCapture(int64_t id) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare(fmt::format(
      "SELECT {} FROM captures c LEFT JOIN expressions e ON e.id = c.expression_id WHERE c.id = ?", kCaptureCols)));
  st.Bind(1, id);
  FR_ASSIGN_OR_RETURN(bool row, st.Step());
  if (!row) return MakeError(ErrorCode::kNotFound, fmt::format("no capture {}", id));
  return ReadCapture(st);
}

Result<std::vector<int64_t>> Store::UnfinishedCaptures() {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st,
                      db_.Prepare("SELECT id FROM captures WHERE status IN ('firing','downloading') ORDER BY id"));
  std::vector<int64_t> out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    out.push_back(st.ColumnInt(0));
  }
  return out;
}

Result<std::vector<CaptureRow>> Store::CapturesOfSession(int64_t session_id) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare(fmt::format(
      "SELECT {} FROM captures c LEFT JOIN expressions e ON e.id = c.expression_id WHERE c.session_id = ? "
      "ORDER BY c.id", kCaptureCols)));
  st.Bind(1, session_id);
  std::vector<CaptureRow> out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    out.push_back(ReadCapture(st));
  }
  return out;
}

Status Store::FinishCapture(int64_t capture_id, CaptureStatus status, double spread_ms, const std::string& flags) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("UPDATE captures SET status = ?, spread_ms = ?, flags = ? WHERE id = ?"));
  st.Bind(1, std::string(CaptureStatusName(status))).Bind(2, spread_ms).Bind(3, flags).Bind(4, capture_id);
  return st.Run();
}

namespace {
constexpr std::pair<ImageState, const char*> kImageStates[] = {
    {ImageState::kExpected, "expected"}, {ImageState::kOnCamera, "on_camera"}, {ImageState::kDownloaded, "downloaded"},
    {ImageState::kVerified, "verified"}, {ImageState::kMissing, "missing"},    {ImageState::kCorrupt, "corrupt"},
    {ImageState::kFailed, "failed"}};
constexpr std::pair<CaptureStatus, const char*> kCaptureStatuses[] = {
    {CaptureStatus::kFiring, "firing"},     {CaptureStatus::kDownloading, "downloading"},
    {CaptureStatus::kComplete, "complete"}, {CaptureStatus::kFlagged, "flagged"},
    {CaptureStatus::kFailed, "failed"}};
constexpr std::pair<ExpressionStatus, const char*> kExpressionStatuses[] = {
    {ExpressionStatus::kPending, "pending"}, {ExpressionStatus::kDone, "done"}, {ExpressionStatus::kFlagged, "flagged"}};
constexpr std::pair<RawScanSource, const char*> kRawScanSources[] = {
    {RawScanSource::kMvs, "mvs"}, {RawScanSource::kFile, "file"}, {RawScanSource::kSimTruth, "sim_truth"}};
constexpr std::pair<TargetKind, const char*> kTargetKinds[] = {
    {TargetKind::kNone, "none"}, {TargetKind::kSphere, "sphere"}, {TargetKind::kBoard, "board"}};
template <class E, size_t N>
const char* NameIn(const std::pair<E, const char*> (&table)[N], E e) {
  for (const auto& [k, v] : table) {
    if (k == e) return v;
  }
  return "?";
}
template <class E, size_t N>
std::optional<E> ParseIn(const std::pair<E, const char*> (&table)[N], std::string_view name) {
  for (const auto& [k, v] : table) {
    if (name == v) return k;
  }
  return std::nullopt;
}
}  // namespace

const char* ImageStateName(ImageState state) { return NameIn(kImageStates, state); }
const char* CaptureStatusName(CaptureStatus status) { return NameIn(kCaptureStatuses, status); }
std::optional<ImageState> ParseImageState(std::string_view name) { return ParseIn(kImageStates, name); }
std::optional<CaptureStatus> ParseCaptureStatus(std::string_view name) { return ParseIn(kCaptureStatuses, name); }
const char* ExpressionStatusName(ExpressionStatus status) { return NameIn(kExpressionStatuses, status); }
std::optional<ExpressionStatus> ParseExpressionStatus(std::string_view name) {
  return ParseIn(kExpressionStatuses, name);
}
const char* TargetKindName(TargetKind kind) { return NameIn(kTargetKinds, kind); }
const char* RawScanSourceName(RawScanSource source) { return NameIn(kRawScanSources, source); }
std::optional<RawScanSource> ParseRawScanSource(std::string_view name) { return ParseIn(kRawScanSources, name); }
std::optional<TargetKind> ParseTargetKind(std::string_view name) { return ParseIn(kTargetKinds, name); }
bool IsFinal(ImageState state) {
  return state != ImageState::kExpected && state != ImageState::kOnCamera && state != ImageState::kDownloaded;
}

CaptureStatus DeriveCaptureStatus(int verified, int total, const std::vector<std::string>& flags) {
  if (verified == 0) return CaptureStatus::kFailed;
  if (verified != total) return CaptureStatus::kFlagged;
  for (const auto& f : flags) {
    if (!IsWarningFlag(f)) return CaptureStatus::kFlagged;
  }
  return CaptureStatus::kComplete;
}

std::vector<std::string> SplitFlags(const std::string& csv) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start < csv.size()) {
    size_t end = csv.find(',', start);
    if (end == std::string::npos) end = csv.size();
    if (end > start) out.push_back(csv.substr(start, end - start));
    start = end + 1;
  }
  return out;
}

std::string JoinFlags(const std::vector<std::string>& flags) { return fmt::format("{}", fmt::join(flags, ",")); }

Status Store::RecordFired(int64_t capture_id, const CaptureTiming& t, const std::vector<ImageTiming>& images) {
  std::lock_guard lock(mu_);
  Transaction tx(db_);
  FR_RETURN_IF_ERROR(tx.begun());
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("UPDATE captures SET spread_ms = ?, timing_flags = ?, sync = ?, "
                                                "shutter_spread_ms = ?, flash_ns = ?, flash_window_ms = ?, "
                                                "status = 'downloading' WHERE id = ?"));
  st.Bind(1, t.spread_ms).Bind(2, t.flags).Bind(3, t.sync).Bind(4, t.shutter_spread_ms).Bind(5, t.flash_ns);
  st.Bind(6, t.flash_window_ms).Bind(7, capture_id);
  FR_RETURN_IF_ERROR(st.Run());
  const std::string now = WallNowIso8601();
  FR_ASSIGN_OR_RETURN(Statement im, db_.Prepare("UPDATE images SET updated_at = ?, planned_release_ns = ?, "
                                                "fired_ns = ?, exposure_ns = ? WHERE id = ? AND capture_id = ?"));
  for (const ImageTiming& i : images) {
    im.Reset();
    im.Bind(1, now).Bind(2, i.planned_ns).Bind(3, i.fired_ns).Bind(4, i.exposure_ns).Bind(5, i.image_id);
    im.Bind(6, capture_id);
    FR_RETURN_IF_ERROR(im.Run());
  }
  return tx.Commit();
}

Status Store::SetCaptureStatus(int64_t capture_id, CaptureStatus status) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("UPDATE captures SET status = ? WHERE id = ?"));
  st.Bind(1, std::string(CaptureStatusName(status))).Bind(2, capture_id);
  return st.Run();
}

Result<std::vector<ImageRow>> Store::QueryImages(const char* where, const std::function<void(Statement&)>& bind) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare(fmt::format("SELECT {} FROM images {}", kImageCols, where)));
  bind(st);
  std::vector<ImageRow> out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    out.push_back(ReadImage(st));
  }
  return out;
}

Result<std::vector<ImageRow>> Store::ImagesOf(int64_t capture_id) {
  return QueryImages("WHERE capture_id = ? ORDER BY camera_index", [&](Statement& s) { s.Bind(1, capture_id); });
}

Result<std::vector<ImageRow>> Store::UnfinishedImages() {
  return QueryImages("WHERE state IN ('expected','on_camera','downloaded') ORDER BY capture_id, camera_index",
                     [](Statement&) {});
}

Result<std::vector<ImageRow>> Store::LateFileCandidates() {
  return QueryImages(
      "WHERE state = 'missing' AND photo_owed = 1 AND card_name = '' AND id > COALESCE((SELECT MAX(j.id) FROM "
      "images j WHERE j.serial = images.serial AND j.card_name != ''), 0) ORDER BY capture_id, camera_index",
      [](Statement&) {});
}

Result<std::vector<std::string>> Store::ClaimedCardFiles(const std::string& serial) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("SELECT card_folder || '/' || card_name FROM images "
                                                "WHERE serial = ? AND card_name != '' AND card_deleted = 0"));
  st.Bind(1, serial);
  std::vector<std::string> out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    out.push_back(st.ColumnText(0));
  }
  return out;
}

Result<int64_t> Store::CountImages(ImageState state) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("SELECT COUNT(*) FROM images WHERE state = ?"));
  st.Bind(1, std::string(ImageStateName(state)));
  FR_ASSIGN_OR_RETURN(bool row, st.Step());
  return row ? st.ColumnInt(0) : 0;
}

#define FR_UPDATE_IMAGE(sql, ...)                                \
  std::lock_guard lock(mu_);                                     \
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare(sql));           \
  st.Bind(1, WallNowIso8601());                                  \
  __VA_ARGS__;                                                   \
  return st.Run()

Status Store::SetImageCardDeleted(int64_t image_id) {
  FR_UPDATE_IMAGE("UPDATE images SET updated_at = ?, card_deleted = 1 WHERE id = ?", st.Bind(2, image_id));
}
Status Store::SetCaptureT0(int64_t capture_id, int64_t t0_ns) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("UPDATE captures SET t0_ns = ? WHERE id = ?"));
  st.Bind(1, t0_ns).Bind(2, capture_id);
  return st.Run();
}
Status Store::SetImageOnCamera(int64_t image_id, const std::string& folder, const std::string& name) {
  FR_UPDATE_IMAGE(
      "UPDATE images SET updated_at = ?, card_folder = ?, card_name = ?, state = 'on_camera', photo_owed = 0 WHERE id "
      "= ?",
      st.Bind(2, folder).Bind(3, name).Bind(4, image_id));
}
Status Store::SetImageDownloaded(int64_t image_id, const std::string& path, int64_t bytes, const std::string& sha,
                                 ImageState state, const std::string& error) {
  FR_UPDATE_IMAGE(
      "UPDATE images SET updated_at = ?, path = ?, bytes = ?, sha256 = ?, state = ?, error = ? WHERE id = ?",
      st.Bind(2, path)
          .Bind(3, bytes)
          .Bind(4, sha)
          .Bind(5, std::string(ImageStateName(state)))
          .Bind(6, error)
          .Bind(7, image_id));
}
Status Store::SetImageMissing(int64_t image_id, const std::string& error, bool photo_owed) {
  FR_UPDATE_IMAGE("UPDATE images SET updated_at = ?, state = 'missing', error = ?, photo_owed = ? WHERE id = ?",
                  st.Bind(2, error).Bind(3, static_cast<int64_t>(photo_owed)).Bind(4, image_id));
}
Status Store::ClearPhotoOwed(int64_t image_id) {
  FR_UPDATE_IMAGE("UPDATE images SET updated_at = ?, photo_owed = 0 WHERE id = ?", st.Bind(2, image_id));
}
Status Store::SetImageState(int64_t image_id, ImageState state, const std::string& error) {
  FR_UPDATE_IMAGE("UPDATE images SET updated_at = ?, state = ?, error = ? WHERE id = ?",
                  st.Bind(2, std::string(ImageStateName(state))).Bind(3, error).Bind(4, image_id));
}

Result<int64_t> Store::SaveCalibration(int shots, const std::map<std::string, Lag>& lags) {
  std::lock_guard lock(mu_);
  Transaction tx(db_);
  FR_RETURN_IF_ERROR(tx.begun());
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("INSERT INTO lag_calibrations(created_at, shots) VALUES (?,?)"));
  st.Bind(1, WallNowIso8601()).Bind(2, shots);
  FR_RETURN_IF_ERROR(st.Run());
  int64_t id = db_.LastInsertId();
  FR_ASSIGN_OR_RETURN(Statement l, db_.Prepare(
      "INSERT INTO camera_lags(calibration_id, serial, lag_ms, stddev_ms, samples) VALUES (?,?,?,?,?)"));
  for (const auto& [serial, lag] : lags) {
    l.Reset();
    l.Bind(1, id).Bind(2, serial).Bind(3, lag.lag_ms).Bind(4, lag.stddev_ms).Bind(5, lag.samples);
    FR_RETURN_IF_ERROR(l.Run());
  }
  FR_RETURN_IF_ERROR(tx.Commit());
  return id;
}

Result<std::pair<int64_t, std::map<std::string, Store::Lag>>> Store::LatestCalibration() {
  std::lock_guard lock(mu_);
  std::pair<int64_t, std::map<std::string, Lag>> out{0, {}};
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare("SELECT MAX(id) FROM lag_calibrations"));
  FR_ASSIGN_OR_RETURN(bool row, st.Step());
  if (!row || st.ColumnIsNull(0)) return out;
  out.first = st.ColumnInt(0);
  FR_ASSIGN_OR_RETURN(Statement l, db_.Prepare(
      "SELECT serial, lag_ms, stddev_ms, samples FROM camera_lags WHERE calibration_id = ?"));
  l.Bind(1, out.first);
  while (true) {
    FR_ASSIGN_OR_RETURN(bool r, l.Step());
    if (!r) break;
    out.second[l.ColumnText(0)] = Lag{l.ColumnDouble(1), l.ColumnDouble(2), static_cast<int>(l.ColumnInt(3))};
  }
  return out;
}

Result<std::vector<CaptureRow>> Store::LatestTargetRun(TargetKind kind) {
  std::lock_guard lock(mu_);
  // The newest first placement (shot), and the placements (shots) of that kind after it.
  FR_ASSIGN_OR_RETURN(
      Statement st,
      db_.Prepare(fmt::format(
          "SELECT {} FROM captures c LEFT JOIN expressions e ON e.id = c.expression_id WHERE c.target_pose >= 0 AND "
          "c.target = ?1 AND c.id >= (SELECT COALESCE(MAX(id), 0) FROM captures WHERE target_pose = 0 AND target = ?1) "
          "ORDER BY c.id",
          kCaptureCols)));
  st.Bind(1, std::string(TargetKindName(kind)));
  std::vector<CaptureRow> out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    out.push_back(ReadCapture(st));
  }
  return out;
}

Result<int64_t> Store::SaveRigCalibration(const RigCalibrationRow& c, const std::vector<CameraGeometryRow>& cams) {
  std::lock_guard lock(mu_);
  Transaction tx(db_);
  FR_RETURN_IF_ERROR(tx.begun());
  FR_ASSIGN_OR_RETURN(
      Statement st,
      db_.Prepare("INSERT INTO rig_calibrations(created_at, first_capture_id, last_capture_id, folder, cameras, "
                  "median_reproj_px, scale_source, previous_id, moved, intrinsics_id) VALUES (?,?,?,?,?,?,?,?,?,?)"));
  st.Bind(1, c.created_at.empty() ? WallNowIso8601() : c.created_at).Bind(2, c.first_capture_id);
  st.Bind(3, c.last_capture_id).Bind(4, c.folder).Bind(5, static_cast<int64_t>(c.cameras));
  st.Bind(6, c.median_reproj_px).Bind(7, c.scale_source).Bind(8, c.previous_id).Bind(9, c.moved);
  st.Bind(10, c.intrinsics_id);
  FR_RETURN_IF_ERROR(st.Run());
  int64_t id = db_.LastInsertId();
  FR_ASSIGN_OR_RETURN(
      Statement g,
      db_.Prepare(
          "INSERT INTO camera_geometry(calibration_id, serial, position, reproj_px, observations, center_x, center_y, "
          "center_z, moved_mm, moved_deg, moved_image_px, moved_threshold_px) VALUES (?,?,?,?,?,?,?,?,?,?,?,?)"));
  for (const auto& r : cams) {
    g.Reset();
    g.Bind(1, id).Bind(2, r.serial).Bind(3, r.position).Bind(4, r.reproj_px).Bind(5, r.observations);
    g.Bind(6, r.center_mm[0]).Bind(7, r.center_mm[1]).Bind(8, r.center_mm[2]).Bind(9, r.moved_mm).Bind(10, r.moved_deg);
    g.Bind(11, r.moved_image_px).Bind(12, r.moved_threshold_px);
    FR_RETURN_IF_ERROR(g.Run());
  }
  FR_RETURN_IF_ERROR(tx.Commit());
  return id;
}

Result<std::optional<RigCalibrationRow>> Store::LatestRigCalibration(int64_t before_capture_id) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(
      Statement st,
      db_.Prepare(
          "SELECT id, created_at, first_capture_id, last_capture_id, folder, cameras, median_reproj_px, scale_source, "
          "previous_id, moved, intrinsics_id FROM rig_calibrations WHERE ? = 0 OR last_capture_id < ? ORDER BY "
          "last_capture_id DESC, id DESC "
          "LIMIT 1"));
  st.Bind(1, before_capture_id).Bind(2, before_capture_id);
  FR_ASSIGN_OR_RETURN(bool row, st.Step());
  if (!row) return std::optional<RigCalibrationRow>();
  RigCalibrationRow r;
  r.id = st.ColumnInt(0);
  r.created_at = st.ColumnText(1);
  r.first_capture_id = st.ColumnInt(2);
  r.last_capture_id = st.ColumnInt(3);
  r.folder = st.ColumnText(4);
  r.cameras = static_cast<int>(st.ColumnInt(5));
  r.median_reproj_px = st.ColumnDouble(6);
  r.scale_source = st.ColumnText(7);
  r.previous_id = st.ColumnInt(8);
  r.moved = st.ColumnText(9);
  r.intrinsics_id = st.ColumnInt(10);
  return std::optional<RigCalibrationRow>(r);
}

Result<int64_t> Store::RecordRawScan(const RawScanRow& r) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(
      Statement st,
      db_.Prepare(
          "INSERT INTO raw_scans(capture_id, created_at, source, calibration_id, path, sha256, bytes, vertices, "
          "faces, area_mm2, extent_x_mm, extent_y_mm, extent_z_mm, fused_points, poisson_depth, footprint_mm, "
          "seconds, recon_version) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?) "
          "ON CONFLICT(capture_id, sha256) DO UPDATE SET created_at = excluded.created_at, "
          "source = excluded.source, calibration_id = excluded.calibration_id, path = excluded.path, "
          "bytes = excluded.bytes, vertices = excluded.vertices, faces = excluded.faces, "
          "area_mm2 = excluded.area_mm2, extent_x_mm = excluded.extent_x_mm, "
          "extent_y_mm = excluded.extent_y_mm, extent_z_mm = excluded.extent_z_mm, "
          "fused_points = excluded.fused_points, poisson_depth = excluded.poisson_depth, "
          "footprint_mm = excluded.footprint_mm, seconds = excluded.seconds, "
          "recon_version = excluded.recon_version"));
  st.Bind(1, r.capture_id).Bind(2, r.created_at.empty() ? WallNowIso8601() : r.created_at);
  st.Bind(3, std::string(RawScanSourceName(r.source))).Bind(4, r.calibration_id).Bind(5, r.path);
  st.Bind(6, r.sha256).Bind(7, r.bytes).Bind(8, r.vertices).Bind(9, r.faces).Bind(10, r.area_mm2);
  st.Bind(11, r.extent_mm[0]).Bind(12, r.extent_mm[1]).Bind(13, r.extent_mm[2]).Bind(14, r.fused_points);
  st.Bind(15, static_cast<int64_t>(r.poisson_depth)).Bind(16, r.footprint_mm).Bind(17, r.seconds);
  st.Bind(18, r.recon_version);
  FR_RETURN_IF_ERROR(st.Run());
  FR_ASSIGN_OR_RETURN(Statement id, db_.Prepare("SELECT id FROM raw_scans WHERE capture_id = ? AND sha256 = ?"));
  id.Bind(1, r.capture_id).Bind(2, r.sha256);
  FR_ASSIGN_OR_RETURN(bool row, id.Step());
  if (!row) return MakeError(ErrorCode::kInternal, "raw scan row vanished after its insert");
  return id.ColumnInt(0);
}

Result<std::vector<RawScanRow>> Store::RawScansOf(int64_t capture_id) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(
      Statement st,
      db_.Prepare("SELECT id, capture_id, created_at, source, calibration_id, path, sha256, bytes, vertices, faces, "
                  "area_mm2, extent_x_mm, extent_y_mm, extent_z_mm, fused_points, poisson_depth, footprint_mm, "
                  "seconds, recon_version FROM raw_scans WHERE capture_id = ? ORDER BY created_at DESC, id DESC"));
  st.Bind(1, capture_id);
  std::vector<RawScanRow> out;
  for (;;) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    RawScanRow r;
    r.id = st.ColumnInt(0);
    r.capture_id = st.ColumnInt(1);
    r.created_at = st.ColumnText(2);
    r.source = ParseRawScanSource(st.ColumnText(3)).value_or(RawScanSource::kFile);  // CHECK keeps it one of them
    r.calibration_id = st.ColumnInt(4);
    r.path = st.ColumnText(5);
    r.sha256 = st.ColumnText(6);
    r.bytes = st.ColumnInt(7);
    r.vertices = st.ColumnInt(8);
    r.faces = st.ColumnInt(9);
    r.area_mm2 = st.ColumnDouble(10);
    for (int k = 0; k < 3; ++k) r.extent_mm[k] = st.ColumnDouble(11 + k);
    r.fused_points = st.ColumnInt(14);
    r.poisson_depth = static_cast<int>(st.ColumnInt(15));
    r.footprint_mm = st.ColumnDouble(16);
    r.seconds = st.ColumnDouble(17);
    r.recon_version = st.ColumnText(18);
    out.push_back(std::move(r));
  }
  return out;
}

Result<int64_t> Store::SaveIntrinsicCalibration(const IntrinsicCalibrationRow& c,
                                                const std::vector<CameraIntrinsicsRow>& cams) {
  std::lock_guard lock(mu_);
  Transaction tx(db_);
  FR_RETURN_IF_ERROR(tx.begun());
  FR_ASSIGN_OR_RETURN(
      Statement st,
      db_.Prepare("INSERT INTO intrinsic_calibrations(created_at, first_capture_id, last_capture_id, folder, cameras, "
                  "median_rms_px) VALUES (?,?,?,?,?,?)"));
  st.Bind(1, c.created_at.empty() ? WallNowIso8601() : c.created_at).Bind(2, c.first_capture_id);
  st.Bind(3, c.last_capture_id).Bind(4, c.folder).Bind(5, static_cast<int64_t>(c.cameras)).Bind(6, c.median_rms_px);
  FR_RETURN_IF_ERROR(st.Run());
  int64_t id = db_.LastInsertId();
  FR_ASSIGN_OR_RETURN(
      Statement g,
      db_.Prepare(
          "INSERT INTO camera_intrinsics(calibration_id, serial, position, width, height, fx, fy, cx, cy, k1, k2, p1, "
          "p2, views, rms_px) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)"));
  for (const auto& r : cams) {
    g.Reset();
    g.Bind(1, id).Bind(2, r.serial).Bind(3, r.position).Bind(4, r.width).Bind(5, r.height).Bind(6, r.fx);
    g.Bind(7, r.fy).Bind(8, r.cx).Bind(9, r.cy).Bind(10, r.k1).Bind(11, r.k2).Bind(12, r.p1).Bind(13, r.p2);
    g.Bind(14, r.views).Bind(15, r.rms_px);
    FR_RETURN_IF_ERROR(g.Run());
  }
  FR_RETURN_IF_ERROR(tx.Commit());
  return id;
}

Result<std::optional<std::pair<IntrinsicCalibrationRow, std::vector<CameraIntrinsicsRow>>>>
Store::LatestIntrinsicCalibration() {
  using Out = std::optional<std::pair<IntrinsicCalibrationRow, std::vector<CameraIntrinsicsRow>>>;
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(
      Statement st,
      db_.Prepare("SELECT id, created_at, first_capture_id, last_capture_id, folder, cameras, median_rms_px FROM "
                  "intrinsic_calibrations ORDER BY id DESC LIMIT 1"));
  FR_ASSIGN_OR_RETURN(bool row, st.Step());
  if (!row) return Out();
  IntrinsicCalibrationRow r;
  r.id = st.ColumnInt(0);
  r.created_at = st.ColumnText(1);
  r.first_capture_id = st.ColumnInt(2);
  r.last_capture_id = st.ColumnInt(3);
  r.folder = st.ColumnText(4);
  r.cameras = static_cast<int>(st.ColumnInt(5));
  r.median_rms_px = st.ColumnDouble(6);
  FR_ASSIGN_OR_RETURN(Statement c, db_.Prepare("SELECT serial, position, width, height, fx, fy, cx, cy, k1, k2, p1, "
                                               "p2, views, rms_px FROM camera_intrinsics "
                                               "WHERE calibration_id = ? ORDER BY position"));
  c.Bind(1, r.id);
  std::vector<CameraIntrinsicsRow> cams;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool more, c.Step());
    if (!more) break;
    CameraIntrinsicsRow k;
    k.serial = c.ColumnText(0);
    k.position = c.ColumnText(1);
    k.width = static_cast<int>(c.ColumnInt(2));
    k.height = static_cast<int>(c.ColumnInt(3));
    k.fx = c.ColumnDouble(4), k.fy = c.ColumnDouble(5), k.cx = c.ColumnDouble(6), k.cy = c.ColumnDouble(7);
    k.k1 = c.ColumnDouble(8), k.k2 = c.ColumnDouble(9), k.p1 = c.ColumnDouble(10), k.p2 = c.ColumnDouble(11);
    k.views = static_cast<int>(c.ColumnInt(12));
    k.rms_px = c.ColumnDouble(13);
    cams.push_back(k);
  }
  return Out(std::make_pair(r, std::move(cams)));
}

void Store::LogEvent(const std::string& kind, const std::string& camera, int64_t capture_id,
                     const std::string& message) {
  std::lock_guard lock(mu_);
  auto st = db_.Prepare("INSERT INTO events(at, kind, camera, capture_id, message) VALUES (?,?,?,?,?)");
  if (!st.ok()) return;
  st->Bind(1, WallNowIso8601()).Bind(2, kind).Bind(3, camera).Bind(4, capture_id).Bind(5, message);
  if (Status s = st->Run(); !s.ok()) Logger("session.store")->error("event log: {}", s.error().ToString());
}

Result<std::vector<Store::EventRow>> Store::RecentEvents(int limit) {
  std::lock_guard lock(mu_);
  FR_ASSIGN_OR_RETURN(Statement st, db_.Prepare(
      "SELECT id, at, kind, camera, capture_id, message FROM events ORDER BY id DESC LIMIT ?"));
  st.Bind(1, limit);
  std::vector<EventRow> out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    out.push_back({st.ColumnInt(0), st.ColumnText(1), st.ColumnText(2), st.ColumnText(3), st.ColumnInt(4),
                   st.ColumnText(5)});
  }
  return out;
}

Result<std::string> Store::IntegrityCheck() {
  std::lock_guard lock(mu_);
  return db_.IntegrityCheck();
}

}  // namespace facerig::session
