facerig_library(facerig_recon_uvmap
  SOURCES uv_raster.cc
  DEPS facerig_recon_mesh facerig_base)
facerig_test(uv_raster_test SOURCES uv_raster_test.cc DEPS facerig_recon_uvmap)
