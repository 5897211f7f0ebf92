#include "common/db/sqlite.h"

#include <fmt/format.h>

namespace facerig {
namespace {

Error SqlError(sqlite3* db, int rc, std::string_view what) {
  ErrorCode code = ErrorCode::kIo;
  if (rc == SQLITE_CONSTRAINT) code = ErrorCode::kAlreadyExists;
  else if (rc == SQLITE_FULL) code = ErrorCode::kResourceExhausted;
  else if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED) code = ErrorCode::kUnavailable;
  else if (rc == SQLITE_CORRUPT || rc == SQLITE_NOTADB) code = ErrorCode::kCorrupt;
  else if (rc == SQLITE_READONLY || rc == SQLITE_PERM) code = ErrorCode::kPermissionDenied;
  const char* msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  return MakeError(code, fmt::format("sqlite {}: {}", what, msg));
}

}  // namespace

Statement::Statement(Statement&& o) noexcept : db_(o.db_), stmt_(o.stmt_), bind_error_(o.bind_error_) {
  o.stmt_ = nullptr;
}
Statement& Statement::operator=(Statement&& o) noexcept {
  if (this != &o) {
    sqlite3_finalize(stmt_);
    db_ = o.db_;
    stmt_ = o.stmt_;
    bind_error_ = o.bind_error_;
    o.stmt_ = nullptr;
  }
  return *this;
}
Statement::~Statement() { sqlite3_finalize(stmt_); }

Statement& Statement::Bind(int index, int64_t value) {
  int rc = sqlite3_bind_int64(stmt_, index, value);
  if (rc != SQLITE_OK && bind_error_.ok()) bind_error_ = SqlError(db_, rc, "bind");
  return *this;
}
Statement& Statement::Bind(int index, double value) {
  int rc = sqlite3_bind_double(stmt_, index, value);
  if (rc != SQLITE_OK && bind_error_.ok()) bind_error_ = SqlError(db_, rc, "bind");
  return *this;
}
Statement& Statement::Bind(int index, std::string_view value) {
  int rc = sqlite3_bind_text(stmt_, index, value.data(), static_cast<int>(value.size()), SQLITE_TRANSIENT);
  if (rc != SQLITE_OK && bind_error_.ok()) bind_error_ = SqlError(db_, rc, "bind");
  return *this;
}
Statement& Statement::BindBlob(int index, const void* data, size_t bytes) {
  int rc = sqlite3_bind_blob64(stmt_, index, data, static_cast<sqlite3_uint64>(bytes), SQLITE_TRANSIENT);
  if (rc != SQLITE_OK && bind_error_.ok()) bind_error_ = SqlError(db_, rc, "bind");
  return *this;
}
Statement& Statement::BindNull(int index) {
  int rc = sqlite3_bind_null(stmt_, index);
  if (rc != SQLITE_OK && bind_error_.ok()) bind_error_ = SqlError(db_, rc, "bind");
  return *this;
}

Result<bool> Statement::Step() {
  if (!bind_error_.ok()) return bind_error_.error();
  int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return SqlError(db_, rc, "step");
}

Status Statement::Run() {
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, Step());
    if (!row) return OkStatus();
  }
}

void Statement::Reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
  bind_error_ = OkStatus();
}

int64_t Statement::ColumnInt(int col) const { return sqlite3_column_int64(stmt_, col); }
double Statement::ColumnDouble(int col) const { return sqlite3_column_double(stmt_, col); }
std::string Statement::ColumnText(int col) const {
  const unsigned char* p = sqlite3_column_text(stmt_, col);
  int n = sqlite3_column_bytes(stmt_, col);
  return p ? std::string(reinterpret_cast<const char*>(p), static_cast<size_t>(n)) : std::string();
}
bool Statement::ColumnIsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }

Result<Database> Database::Open(const std::filesystem::path& path, const Options& options) {
  Database d;
  int flags = SQLITE_OPEN_NOMUTEX | (options.read_only ? SQLITE_OPEN_READONLY
                                                       : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  int rc = sqlite3_open_v2(path.c_str(), &d.db_, flags, nullptr);
  if (rc != SQLITE_OK) {
    Error e = SqlError(d.db_, rc, "open " + path.string());
    return e;
  }
  sqlite3_extended_result_codes(d.db_, 0);
  sqlite3_busy_timeout(d.db_, options.busy_timeout_ms);
  if (!options.read_only && options.wal) FR_RETURN_IF_ERROR(d.ExecScript("PRAGMA journal_mode=WAL;"));
  FR_RETURN_IF_ERROR(d.ExecScript("PRAGMA foreign_keys=ON; PRAGMA synchronous=NORMAL;"));
  return d;
}

Database::Database(Database&& o) noexcept : db_(o.db_) { o.db_ = nullptr; }
Database& Database::operator=(Database&& o) noexcept {
  if (this != &o) {
    sqlite3_close_v2(db_);
    db_ = o.db_;
    o.db_ = nullptr;
  }
  return *this;
}
Database::~Database() { sqlite3_close_v2(db_); }

Result<Statement> Database::Prepare(std::string_view sql) {
  sqlite3_stmt* stmt = nullptr;
  int rc = sqlite3_prepare_v2(db_, sql.data(), static_cast<int>(sql.size()), &stmt, nullptr);
  if (rc != SQLITE_OK) return SqlError(db_, rc, "prepare");
  return Statement(db_, stmt);
}

Status Database::ExecScript(const char* sql) {
  char* err = nullptr;
  int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string msg = err ? err : sqlite3_errstr(rc);
    sqlite3_free(err);
    return MakeError(rc == SQLITE_BUSY ? ErrorCode::kUnavailable : ErrorCode::kIo, "sqlite exec: " + msg);
  }
  return OkStatus();
}

Result<int> Database::SchemaVersion() {
  FR_RETURN_IF_ERROR(ExecScript(
      "CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL, applied_at TEXT NOT NULL "
      "DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ','now')));"));
  FR_ASSIGN_OR_RETURN(Statement st, Prepare("SELECT COALESCE(MAX(version), 0) FROM schema_version"));
  FR_ASSIGN_OR_RETURN(bool row, st.Step());
  return row ? static_cast<int>(st.ColumnInt(0)) : 0;
}

Status Database::Migrate(const std::vector<Migration>& migrations) {
  FR_ASSIGN_OR_RETURN(int current, SchemaVersion());
  int latest = migrations.empty() ? 0 : migrations.back().version;
  if (current > latest) {
    return MakeError(ErrorCode::kFailedPrecondition,
                     fmt::format("database schema version {} is newer than this program's {}; "
                                 "upgrade facerig",
                                 current, latest));
  }
  for (const Migration& m : migrations) {
    if (m.version <= current) continue;
    Transaction tx(*this);
    FR_RETURN_IF_ERROR(tx.begun());
    FR_RETURN_IF_ERROR(ExecScript(m.sql));
    FR_ASSIGN_OR_RETURN(Statement st, Prepare("INSERT INTO schema_version(version) VALUES (?)"));
    FR_RETURN_IF_ERROR(st.Bind(1, m.version).Run());
    FR_RETURN_IF_ERROR(tx.Commit());
  }
  return OkStatus();
}

Result<std::string> Database::IntegrityCheck() {
  FR_ASSIGN_OR_RETURN(Statement st, Prepare("PRAGMA integrity_check"));
  std::string out;
  while (true) {
    FR_ASSIGN_OR_RETURN(bool row, st.Step());
    if (!row) break;
    if (!out.empty()) out += "\n";
    out += st.ColumnText(0);
  }
  return out;
}

int64_t Database::LastInsertId() const { return sqlite3_last_insert_rowid(db_); }
int Database::Changes() const { return sqlite3_changes(db_); }
Status Database::Begin() { return ExecScript("BEGIN IMMEDIATE"); }
Status Database::Commit() { return ExecScript("COMMIT"); }
Status Database::Rollback() { return ExecScript("ROLLBACK"); }

}  // namespace facerig
