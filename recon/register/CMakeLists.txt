facerig_library(facerig_recon_register
  SOURCES similarity.cc model_fit.cc deformation_graph.cc nicp.cc register.cc reference_surface.cc
  DEPS facerig_recon_template facerig_recon_transfer facerig_recon_geom facerig_base facerig_cholmod)
facerig_test(register_test SOURCES register_test.cc
  DEPS facerig_recon_register facerig_recon_scan facerig_recon_testing facerig_recon_eval LABEL unit TIMEOUT 1500)
facerig_benchmark(register_bench SOURCES register_bench.cc
  DEPS facerig_recon_register facerig_recon_testing facerig_recon_landmarks facerig_recon_mesh)
facerig_test(reference_surface_test SOURCES reference_surface_test.cc
  DEPS facerig_recon_register facerig_recon_testing LABEL unit TIMEOUT 600)
facerig_test(model_fit_test SOURCES model_fit_test.cc DEPS facerig_recon_register facerig_recon_geom LABEL unit TIMEOUT 300)
facerig_test(deformation_graph_test SOURCES deformation_graph_test.cc DEPS facerig_recon_register LABEL unit)
facerig_test(nicp_test SOURCES nicp_test.cc DEPS facerig_recon_register facerig_recon_geom LABEL unit TIMEOUT 300)
facerig_test(out_of_model_test SOURCES out_of_model_test.cc
  DEPS facerig_recon_register facerig_recon_testing facerig_recon_eval LABEL unit TIMEOUT 900)
