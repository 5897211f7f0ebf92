facerig_library(facerig_base
  SOURCES result.cc log.cc time.cc huge_pages.cc
  DEPS spdlog::spdlog fmt::fmt Threads::Threads)
facerig_test(base_test SOURCES result_test.cc time_test.cc huge_pages_test.cc stats_test.cc DEPS facerig_base)
