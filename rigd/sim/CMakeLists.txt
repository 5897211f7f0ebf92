# The sim plug-in backend (FACERIG_SIM_BACKEND): rigd over hw_sim's simulated rig.
facerig_library(facerig_rigd_sim
  SOURCES sim_backend.cc sim_camera.cc
  DEPS facerig_rigd_backend facerig_hw_sim_rig facerig_hw_sim_render facerig_ict)
facerig_test(sim_backend_test SOURCES sim_backend_test.cc camera_worker_test.cc
  DEPS facerig_rigd_sim facerig_rigd_capture facerig_jpeg)
