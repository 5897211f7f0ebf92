facerig_library(facerig_fs
  SOURCES atomic_file.cc checksum.cc names.cc
  DEPS facerig_base OpenSSL::Crypto)
facerig_test(fs_test SOURCES atomic_file_test.cc checksum_test.cc names_test.cc DEPS facerig_fs)
