facerig_library(facerig_db
  SOURCES sqlite.cc
  DEPS facerig_base PkgConfig::SQLITE3)
facerig_test(db_test SOURCES sqlite_test.cc DEPS facerig_db)
