facerig_library(facerig_recon_geom
  SOURCES topology.cc surface_index.cc subdivide.cc
  DEPS facerig_recon_mesh facerig_base Eigen3::Eigen embree)
facerig_test(geom_test SOURCES geom_test.cc DEPS facerig_recon_geom)
