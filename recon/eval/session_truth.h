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
};

// Reads <session_out>/session.json (written by `recon session`) and the captures it names from `db`.
// Expressions that failed in the session are skipped; none left is an error.
Result<std::vector<EvalItem>> SessionEvalItems(const std::filesystem::path& session_out,
                                               const std::filesystem::path& db);

}  // namespace facerig::recon
