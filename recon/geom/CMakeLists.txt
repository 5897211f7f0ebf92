facerig_library(facerig_recon_geom
  SOURCES topology.cc surface_index.cc subdivide.cc observability.cc
  DEPS facerig_recon_mesh facerig_base Eigen3::Eigen embree)
facerig_test(geom_test SOURCES geom_test.cc DEPS facerig_recon_geom)
facerig_test(observability_test SOURCES observability_test.cc DEPS facerig_recon_geom LABEL unit)
