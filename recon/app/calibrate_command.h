// `recon calibrate`: the rig's geometric calibration from the newest photos of its calibration target
// (rigctl calibrate-rig), recorded in rigd's database; and the calibration a session's captures use.
#pragma once

#include <filesystem>
#include <string>

#include "common/base/result.h"
#include "recon/calib/rig_calibration.h"

namespace facerig::session {
class Store;
}

namespace facerig::recon {

struct CalibrateArgs {
  std::filesystem::path db;        // rigd's SQLite database
  int64_t capture = 0;             // a target capture id (0 = placement 0 of the newest target run)
  std::filesystem::path rig_file;  // the rig file (empty = config/rig.json of this build)
  std::filesystem::path out;       // workspace and outputs (empty = <the capture's folder>/geometry)
  CalibrateOptions options;
};
Status RunCalibrate(const CalibrateArgs& args);

// The rig file in use: --rig-file, else config/rig.json.
std::filesystem::path RigFileOf(const std::filesystem::path& rig_file);

// The rig calibration for captures from `first_capture_id` on: the one made from the newest target
// photos taken before it (kFailedPrecondition naming rigctl calibrate-rig and recon calibrate if none).
struct SessionCalibration {
  int64_t id = 0;
  std::filesystem::path params;  // its params.json
  double median_reproj_px = 0;
  std::string moved;  // cameras it found moved
};
Result<SessionCalibration> FindSessionCalibration(session::Store& store, int64_t first_capture_id);

}  // namespace facerig::recon
