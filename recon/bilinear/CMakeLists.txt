#The bilinear model : Tucker(HOSVD on the identity mode) of the subjects' rigs, incremental updates,
#versioned model files and their SQLite registry.
facerig_library(facerig_recon_bilinear SOURCES bilinear_model.cc DEPS facerig_recon_rig facerig_fs facerig_db
                    facerig_base Eigen3::Eigen)
    facerig_test(bilinear_test SOURCES bilinear_test.cc DEPS facerig_recon_bilinear LABEL unit TIMEOUT 300)
