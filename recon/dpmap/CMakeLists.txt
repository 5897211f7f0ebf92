facerig_library(facerig_recon_dpmap
  SOURCES displacement.cc dpmap_io.cc rebuild.cc
  DEPS facerig_recon_uvmap facerig_recon_geom facerig_recon_mesh facerig_image facerig_fs
       OpenEXR::OpenEXR nlohmann_json::nlohmann_json fmt::fmt)
facerig_test(dpmap_test SOURCES dpmap_test.cc
  DEPS facerig_recon_dpmap facerig_recon_register facerig_recon_scan facerig_recon_testing LABEL unit TIMEOUT 900 COST 90)
facerig_benchmark(dpmap_bench SOURCES dpmap_bench.cc DEPS facerig_recon_dpmap facerig_recon_register facerig_recon_testing)
