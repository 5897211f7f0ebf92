#include "common/session/layout.h"

#include <fmt/format.h>

namespace facerig::session {
namespace fs = std::filesystem;

fs::path Layout::SessionDir(const fs::path& root, const std::string& subject_code, const std::string& session_name) {
  return root / "subjects" / subject_code / session_name;
}

fs::path Layout::CaptureDir(const fs::path& session_dir, int ordinal, const std::string& expression, int take) {
  return session_dir / fmt::format("{:02d}_{}", ordinal, expression) / fmt::format("take{}", take);
}

fs::path Layout::LagCalibrationDir(const fs::path& root, const std::string& trigger_id) {
  return root / "calibration" / trigger_id;
}

fs::path Layout::TargetCaptureDir(const fs::path& root, const std::string& trigger_id) {
  return root / "calibration" / fmt::format("target_{}", trigger_id);
}

fs::path Layout::BoardCaptureDir(const fs::path& root, const std::string& trigger_id) {
  return root / "calibration" / fmt::format("board_{}", trigger_id);
}

fs::path Layout::IntrinsicsDir(const fs::path& board_capture_dir) { return board_capture_dir / "intrinsics"; }

fs::path Layout::IntrinsicsFile(const fs::path& intrinsics_dir) { return intrinsics_dir / "intrinsics.json"; }

std::string Layout::ImageName(const std::string& position, const std::string& serial) {
  return fmt::format("{}_{}.jpg", position, serial);
}

fs::path Layout::ImagePath(const fs::path& capture_dir, const std::string& position, const std::string& serial) {
  return capture_dir / ImageName(position, serial);
}

fs::path Layout::TruthDir(const fs::path& capture_dir) { return capture_dir / "truth"; }

fs::path Layout::GeometryDir(const fs::path& target_capture_dir) { return target_capture_dir / "geometry"; }

fs::path Layout::CamerasFile(const fs::path& geometry_dir) { return geometry_dir / "params.json"; }

}  // namespace facerig::session
