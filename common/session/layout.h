// Every path of the session tree on disk, decided here and nowhere else: rigd writes the tree, recon
// reads it, and both ask these functions. Folders are recorded in SQLite as absolute paths when they are
// made (sessions.folder, captures.folder), so a tree moved to another disk is opened through its
// database, not by re-deriving names.
//
//   <root>/subjects/<subject code>/<session name>/         SessionDir   (session name: <code>_<UTC stamp>)
//     <NN>_<expression>/take<K>/                           CaptureDir   (NN: the expression's 1-based
//                                                                        place in the protocol)
//       <position>_<serial>.jpg                            ImagePath    (one per body)
//       truth/                                             TruthDir     (only a stage with ground truth,
//                                                                        the simulator's, writes it; what
//                                                                        may read it: tests/truth_boundary_test.sh)
//   <root>/calibration/<trigger id>/                       LagCalibrationDir (calibrate-lag's test shots)
//   <root>/calibration/target_<trigger id>/                TargetCaptureDir  (calibrate-rig's placements)
//     geometry/                                            GeometryDir  (recon calibrate's default output)
//       params.json                                        CamerasFile  (FaceScape params.json)
//   <root>/calibration/board_<trigger id>/                 BoardCaptureDir   (calibrate-intrinsics' shots)
//     intrinsics/                                          IntrinsicsDir (recon calibrate-intrinsics' output)
//       intrinsics.json                                    IntrinsicsFile
#pragma once

#include <filesystem>
#include <string>

namespace facerig::session {

struct Layout {
  static std::filesystem::path SessionDir(const std::filesystem::path& root, const std::string& subject_code,
                                          const std::string& session_name);
  // `ordinal`: 1-based place of the expression in the session's protocol; `take`: 1, 2, ...
  static std::filesystem::path CaptureDir(const std::filesystem::path& session_dir, int ordinal,
                                          const std::string& expression, int take);
  static std::filesystem::path LagCalibrationDir(const std::filesystem::path& root, const std::string& trigger_id);
  static std::filesystem::path TargetCaptureDir(const std::filesystem::path& root, const std::string& trigger_id);
  static std::filesystem::path BoardCaptureDir(const std::filesystem::path& root, const std::string& trigger_id);
  static std::filesystem::path IntrinsicsDir(const std::filesystem::path& board_capture_dir);
  static std::filesystem::path IntrinsicsFile(const std::filesystem::path& intrinsics_dir);
  // The file name of a body's photo in a capture folder, and its path.
  static std::string ImageName(const std::string& position, const std::string& serial);
  static std::filesystem::path ImagePath(const std::filesystem::path& capture_dir, const std::string& position,
                                         const std::string& serial);
  static std::filesystem::path TruthDir(const std::filesystem::path& capture_dir);
  static std::filesystem::path GeometryDir(const std::filesystem::path& target_capture_dir);
  // The cameras of a calibration folder (GeometryDir, or any folder `recon calibrate --out` wrote).
  static std::filesystem::path CamerasFile(const std::filesystem::path& geometry_dir);
};

}  // namespace facerig::session
