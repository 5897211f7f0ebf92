// The template for recon's tests that need only its topology, UVs, regions and landmarks: loaded once
// per process, without blendshapes, with `identities` identity modes (0 = none). For tests only.
#pragma once

#include "recon/template/template.h"

namespace facerig::recon::testing {

// Aborts the test program (throws) when the ICT FaceKit cannot be read.
const Template& SkinTemplate(int identities = 0);

}  // namespace facerig::recon::testing
