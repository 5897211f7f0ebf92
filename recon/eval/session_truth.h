// Where the simulator's truth of a `recon session` output lies: for each expression reconstructed, its
// TU mesh and the truth mesh of the capture it came from (through rigd's database). Only recon/eval
// opens truth/ (see tests/truth_boundary_test.sh).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

struct EvalItem {
  std::string name;                 // expression
  std::filesystem::path tu, truth;  // <session_out>/<name>/tu.obj, <capture>/truth/mesh_base.obj
  // When the scans came from the photos and the cameras from a rig calibration (its own gauge: the rig's design frame,
  // the target's scale): that params.json and the capture's truth/params.json, so that the TU mesh is
  // compared in the truth's frame through the cameras (a similarity of the camera centres), never
  // through the face itself.
  std::filesystem::path calibration, truth_params;
  // The raw scan the TU mesh was registered to (<session_out>/<name>/scan.ply; empty when not there),
  // scored against the capture's dense truth (recon/eval/scan_error.h) in the same frame as the TU mesh.
  std::filesystem::path scan;
};

// Reads <session_out>/session.json (written by `recon session`) and the captures it names from `db`.
// Expressions that failed in the session are skipped; none left is an error.
Result<std::vector<EvalItem>> SessionEvalItems(const std::filesystem::path& session_out,
                                               const std::filesystem::path& db);

}  // namespace facerig::recon
