#include "recon/eval/session_truth.h"

#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "common/session/layout.h"
#include "common/session/store.h"

namespace facerig::recon {
namespace fs = std::filesystem;
using nlohmann::json;

// The expressions of a `recon session` output, each with its capture's truth mesh.
Result<std::vector<EvalItem>> SessionEvalItems(const fs::path& session_out, const fs::path& db) {
  std::ifstream in(session_out / "session.json");
  if (!in)
    return MakeError(ErrorCode::kNotFound,
                     fmt::format("{}: no session.json (not a `recon session` output?)", session_out.string()));
  json sj = json::parse(in, nullptr, false);
  if (sj.is_discarded() || !sj.contains("expressions")) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("{}: malformed session.json", session_out.string()));
  }
  FR_ASSIGN_OR_RETURN(auto store, session::Store::OpenReadOnly(db));
  std::vector<EvalItem> items;
  fs::path calibration;
  // Only scans made from the photos are in the calibration's frame (a scan file or the simulator's truth
  // scan keeps its own).
  const bool mvs_scans = sj.value("scans", "").rfind("multi-view stereo", 0) == 0;
  if (mvs_scans && sj.contains("calibration") && sj["calibration"].is_object()) {
    calibration = sj["calibration"].value("params", "");
  }
  for (const auto& e : sj["expressions"]) {
    if (e.contains("error") || !e.contains("capture")) continue;  // failed in the session: nothing to compare
    const std::string name = e.value("expression", "");
    auto cap = store->GetCapture(e["capture"].get<int64_t>());
    if (!cap.ok()) return cap.error().WithContext(name);
    const fs::path truth = session::Layout::TruthDir(cap->folder);
    const fs::path scan = session_out / name / "scan.ply";
    items.push_back({name, session_out / name / "tu.obj", truth / "mesh_base.obj", calibration,
                     calibration.empty() ? fs::path() : truth / "params.json",
                     mvs_scans && fs::exists(scan) ? scan : fs::path()});
  }
  if (items.empty())
    return MakeError(ErrorCode::kNotFound, fmt::format("{}: no reconstructed expressions", session_out.string()));
  return items;
}

}  // namespace facerig::recon
