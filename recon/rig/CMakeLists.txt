# Example-based rigging: a subject's 52 blendshapes from its 20 TU meshes (Ceres for the bounded weights).
facerig_library(facerig_recon_rig
  SOURCES blendshapes.cc bounded_ls.cc example_rig.cc rig_io.cc
  DEPS facerig_recon_template facerig_recon_transfer facerig_recon_register facerig_protocol facerig_fs facerig_base Ceres::ceres)
facerig_test(rig_test SOURCES rig_test.cc
  DEPS facerig_recon_rig facerig_recon_testing LABEL unit TIMEOUT 600 COST 65)
facerig_benchmark(rig_bench SOURCES rig_bench.cc DEPS facerig_recon_rig facerig_recon_testing)
