facerig_library(facerig_rigd_store
  SOURCES store.cc
  DEPS facerig_db facerig_fs facerig_protocol)
facerig_test(store_test SOURCES store_test.cc DEPS facerig_rigd_store)
facerig_benchmark(store_bench SOURCES store_bench.cc DEPS facerig_rigd_store)
