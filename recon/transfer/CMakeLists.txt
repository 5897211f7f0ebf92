facerig_library(facerig_recon_transfer
  SOURCES deformation_transfer.cc
  DEPS facerig_base Eigen3::Eigen fmt::fmt)
facerig_test(transfer_test SOURCES transfer_test.cc
  DEPS facerig_recon_transfer facerig_recon_template facerig_recon_testing LABEL unit TIMEOUT 300)
