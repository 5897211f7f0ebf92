#include "common/db/sqlite.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

namespace facerig {
namespace {
namespace fs = std::filesystem;

class SqliteTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = fs::temp_directory_path() / ("fr_sqlite_" + std::to_string(::getpid()) + ".db");
    fs::remove(path_);
  }
  void TearDown() override {
    for (const char* s : {"", "-wal", "-shm"}) fs::remove(path_.string() + s);
  }
  fs::path path_;
};

const std::vector<Migration> kMigrations = {
    {1, "CREATE TABLE parent (id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE);"},
    {2, "CREATE TABLE child (id INTEGER PRIMARY KEY, parent_id INTEGER NOT NULL REFERENCES parent(id));"},
};

TEST_F(SqliteTest, MigratesOnceAndKeepsVersion) {
  {
    auto db = Database::Open(path_);
    ASSERT_TRUE(db.ok()) << db.error().ToString();
    ASSERT_TRUE(db->Migrate(kMigrations).ok());
    EXPECT_EQ(*db->SchemaVersion(), 2);
  }
  auto db = Database::Open(path_);
  ASSERT_TRUE(db->Migrate(kMigrations).ok());  // no-op the second time
  EXPECT_EQ(*db->SchemaVersion(), 2);
  // A program older than the file refuses it.
  Status old = db->Migrate({kMigrations[0]});
  ASSERT_FALSE(old.ok());
  EXPECT_EQ(old.error().code, ErrorCode::kFailedPrecondition);
}

TEST_F(SqliteTest, BoundParametersForeignKeysAndRollback) {
  auto db = Database::Open(path_);
  ASSERT_TRUE(db->Migrate(kMigrations).ok());
  auto ins = db->Prepare("INSERT INTO parent(name) VALUES (?)");
  ASSERT_TRUE(ins.ok());
  ASSERT_TRUE(ins->Bind(1, "x'); DROP TABLE parent; --").Run().ok());
  ins->Reset();
  Status dup = ins->Bind(1, "x'); DROP TABLE parent; --").Run();
  ASSERT_FALSE(dup.ok());
  EXPECT_EQ(dup.error().code, ErrorCode::kAlreadyExists);
  // Foreign keys are enforced.
  auto child = db->Prepare("INSERT INTO child(parent_id) VALUES (?)");
  EXPECT_FALSE(child->Bind(1, 999).Run().ok());
  {
    Transaction tx(*db);
    ASSERT_TRUE(tx.begun().ok());
    auto i2 = db->Prepare("INSERT INTO parent(name) VALUES ('rolled back')");
    ASSERT_TRUE(i2->Run().ok());
  }  // no Commit: rolled back
  auto count = db->Prepare("SELECT COUNT(*) FROM parent");
  ASSERT_TRUE(*count->Step());
  EXPECT_EQ(count->ColumnInt(0), 1);
  EXPECT_EQ(*db->IntegrityCheck(), "ok");
  auto mode = db->Prepare("PRAGMA journal_mode");
  ASSERT_TRUE(*mode->Step());
  EXPECT_EQ(mode->ColumnText(0), "wal");
}

}  // namespace
}  // namespace facerig
