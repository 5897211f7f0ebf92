# The session library: rigd's SQLite records (schema, migrations, typed rows; rigd writes, recon opens
# read-only) and the folder layout of the session tree (every path from one place).
facerig_library(facerig_session
  SOURCES store.cc layout.cc capture_flag.cc
  DEPS facerig_db facerig_fs facerig_protocol fmt::fmt)
facerig_test(store_test SOURCES store_test.cc layout_test.cc capture_flag_test.cc DEPS facerig_session)
facerig_benchmark(store_bench SOURCES store_bench.cc DEPS facerig_session)
