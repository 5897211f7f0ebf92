// What a simulated body photographs. The sim camera asks its ImageSource for the JPEG of each exposure;
// the pattern source below stands in until the renderer (hw_sim/render) serves real renders through the
// same interface.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "common/base/result.h"
#include "common/base/time.h"

namespace facerig::sim {

// What is in front of the rig: set by the capture controller through the sim stage.
struct Scene {
  std::string subject;     // pseudonymous subject id ("" = empty rig)
  std::string expression;  // protocol expression name ("" = none)
  uint64_t subject_seed = 0;
  uint64_t take = 0;       // counts the captures of (subject, expression): each take is posed and performed anew
  int target_pose = -1;    // >= 0: the rig's calibration target (rig file), placed anew for each pose; no subject
  int board_shot = -1;     // >= 0: the intrinsics board (rig file) held before each body, shot k of its sequence
};

struct Shot {
  int camera = 0;          // rig index
  std::string serial;
  std::string model;
  std::string position;
  int width_px = 0;        // image size at the sim's scale
  int height_px = 0;
  size_t target_bytes = 0; // realistic file size at this scale (full-scale MB x scale^2)
  int64_t shot_number = 0; // the body's shutter count
  MonoNs exposure_ns = 0;  // exposure instant, CLOCK_MONOTONIC (the flash's, when a strobe lit the frame)
  double light = 1;        // exposure against a normal one (< 1: the frame missed the rig's flash)
  std::string wall_time;   // "YYYY:MM:DD HH:MM:SS" for EXIF
  Scene scene;
};

class ImageSource {
 public:
  virtual ~ImageSource() = default;
  // The complete JPEG file the body writes for `shot`.
  virtual Result<std::string> Capture(const Shot& shot) = 0;
};

// Deterministic generated patterns (per camera, scene and shot), with the EXIF a body writes and padding
// up to the realistic file size.
std::unique_ptr<ImageSource> MakePatternSource(uint64_t seed);

}  // namespace facerig::sim
