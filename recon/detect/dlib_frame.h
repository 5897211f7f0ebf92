// Private to recon/detect: the dlib images and rectangles behind FaceDetector, FaceLandmarker and the
// trainer, so that detection and the predictor's crop are made one way for run time and training.
#pragma once

#include <dlib/image_processing.h>

#include "recon/detect/face_landmarker.h"

namespace facerig::recon::detect_internal {

dlib::array2d<unsigned char> ToDlib(const GrayImage& g);

// The predictor's working crop of `box` in `image`: the resampled crop and the box in its pixels
// (dlib's inclusive integer rectangle, pixel-centre convention).
struct DlibCrop {
  FaceCrop crop;
  dlib::array2d<unsigned char> image;
  dlib::rectangle box;
};
DlibCrop MakeDlibCrop(const GrayImage& image, const FaceBox& box);

}  // namespace facerig::recon::detect_internal
