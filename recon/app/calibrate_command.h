// `recon calibrate`: the rig's geometric calibration from the newest photos of its calibration target
// (rigctl calibrate-rig), recorded in rigd's database; and the calibration a session's captures use.
#pragma once

#include <filesystem>
#include <string>

#include "common/base/result.h"
#include "recon/calib/intrinsics.h"
#include "recon/calib/rig_calibration.h"

namespace facerig::session {
class Store;
}

namespace facerig::recon {

// Where `recon calibrate` takes each body's intrinsics from.
enum class IntrinsicsSource {
  kAuto,   // the newest intrinsic calibration recorded, else the lenses' marked values (warned)
  kBoard,  // the newest intrinsic calibration recorded (an error if there is none)
  kLens,   // the lenses' marked focal lengths, centred, no distortion (rig file)
};

struct CalibrateArgs {
  std::filesystem::path db;        // rigd's SQLite database
  int64_t capture = 0;             // a target capture id (0 = placement 0 of the newest target run)
  std::filesystem::path rig_file;  // the rig file (empty = config/rig.json of this build)
  std::filesystem::path out;       // workspace and outputs (empty = <the capture's folder>/geometry)
  IntrinsicsSource intrinsics = IntrinsicsSource::kAuto;
  CalibrateOptions options;
};
Status RunCalibrate(const CalibrateArgs& args);

// `recon calibrate-intrinsics`: each body's intrinsics from the newest run of board photos (rigctl
// calibrate-intrinsics), written to intrinsics.json and recorded in rigd's database. A body that does
// not calibrate is named (kFailedPrecondition after the others are recorded).
struct CalibrateIntrinsicsArgs {
  std::filesystem::path db;        // rigd's SQLite database
  std::filesystem::path rig_file;  // the rig file (empty = config/rig.json of this build)
  std::filesystem::path out;       // intrinsics.json's folder (empty = <the run's first folder>/intrinsics)
  IntrinsicsOptions options;
};
Status RunCalibrateIntrinsics(const CalibrateIntrinsicsArgs& args);

// The rig file in use: --rig-file, else config/rig.json.
std::filesystem::path RigFileOf(const std::filesystem::path& rig_file);

}  // namespace facerig::recon
