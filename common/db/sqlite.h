// A small SQLite wrapper: WAL journal, foreign keys on, a busy timeout, prepared statements with bound
// parameters only (no SQL is ever built from input), transactions as RAII, and schema migrations tracked
// in a `schema_version` table. A Database is used from one thread at a time (SQLITE_OPEN_NOMUTEX);
// give each thread its own or guard it.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/base/result.h"

namespace facerig {

class Statement {
 public:
  Statement(Statement&&) noexcept;
  Statement& operator=(Statement&&) noexcept;
  ~Statement();

  // Parameters are 1-based, as in SQLite. Each returns *this for chaining.
  Statement& Bind(int index, int64_t value);
  Statement& Bind(int index, int value) { return Bind(index, static_cast<int64_t>(value)); }
  Statement& Bind(int index, double value);
  Statement& Bind(int index, std::string_view value);
  Statement& Bind(int index, const char* value) { return Bind(index, std::string_view(value)); }
  Statement& Bind(int index, const std::string& value) { return Bind(index, std::string_view(value)); }
  Statement& BindNull(int index);
  // The bytes as a BLOB (copied).
  Statement& BindBlob(int index, const void* data, size_t bytes);
  template <typename T>
  Statement& Bind(int index, const std::optional<T>& value) {
    return value ? Bind(index, *value) : BindNull(index);
  }

  // Steps once: true when a row is ready, false when done.
  Result<bool> Step();
  // Steps to completion, for statements that return no rows.
  Status Run();
  // Resets for re-use with new bindings.
  void Reset();

  int64_t ColumnInt(int col) const;
  double ColumnDouble(int col) const;
  std::string ColumnText(int col) const;
  bool ColumnIsNull(int col) const;

 private:
  friend class Database;
  Statement(sqlite3* db, sqlite3_stmt* stmt) : db_(db), stmt_(stmt) {}
  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
  Status bind_error_;
};

struct Migration {
  int version;      // 1, 2, 3 ... applied in order, each once
  const char* sql;  // DDL, may hold several statements
};

class Database {
 public:
  struct Options {
    int busy_timeout_ms = 5000;  // how long a writer waits for another connection's lock
    bool read_only = false;      // open without write access
    // Switch the file to WAL journaling (ours). false keeps the file's own journal mode: another
    // program's database (COLMAP's), which that program opens again after us.
    bool wal = true;
  };

  static Result<Database> Open(const std::filesystem::path& path, const Options& options);
  static Result<Database> Open(const std::filesystem::path& path) { return Open(path, Options{}); }
  Database(Database&&) noexcept;
  Database& operator=(Database&&) noexcept;
  ~Database();

  Result<Statement> Prepare(std::string_view sql);
  // Runs constant DDL/pragma text (never text built from input).
  Status ExecScript(const char* sql);
  // Applies the migrations newer than the stored version in one transaction each.
  Status Migrate(const std::vector<Migration>& migrations);
  Result<int> SchemaVersion();
  // "ok" or the problems PRAGMA integrity_check lists.
  Result<std::string> IntegrityCheck();
  int64_t LastInsertId() const;
  int Changes() const;

  Status Begin();   // BEGIN IMMEDIATE
  Status Commit();
  Status Rollback();

 private:
  Database() = default;
  sqlite3* db_ = nullptr;
};

// Rolls back unless Commit() was called.
class Transaction {
 public:
  explicit Transaction(Database& db) : db_(db) { begun_ = db_.Begin(); }
  ~Transaction() {
    if (begun_.ok() && !done_) (void)db_.Rollback();
  }
  const Status& begun() const { return begun_; }
  Status Commit() {
    done_ = true;
    return db_.Commit();
  }

 private:
  Database& db_;
  Status begun_;
  bool done_ = false;
};

}  // namespace facerig
