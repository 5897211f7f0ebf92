facerig_library(facerig_fs
  SOURCES atomic_file.cc checksum.cc names.cc array_file.cc
  DEPS facerig_base OpenSSL::Crypto Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
facerig_test(fs_test SOURCES atomic_file_test.cc checksum_test.cc names_test.cc array_file_test.cc DEPS facerig_fs)
