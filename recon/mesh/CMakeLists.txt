facerig_library(facerig_recon_mesh
  SOURCES mesh.cc
  DEPS facerig_fs Eigen3::Eigen OpenMeshCore)
facerig_test(mesh_test SOURCES mesh_test.cc DEPS facerig_recon_mesh)
