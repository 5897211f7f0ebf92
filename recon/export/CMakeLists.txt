# FaceScape-format exports: the bilinear model as .npz for the FaceScape toolkit, the TU layout.
facerig_library(facerig_recon_export
  SOURCES npz.cc facescape_export.cc
  DEPS facerig_recon_bilinear facerig_recon_template facerig_recon_mesh facerig_camera facerig_fs facerig_opencv ZLIB::ZLIB)
facerig_test(export_test SOURCES export_test.cc DEPS facerig_recon_export)
