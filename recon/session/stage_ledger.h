// Which stages of a capture's reconstruction are done, for resuming: a stage is skipped when it was
// recorded with exactly the inputs it has now and every file it wrote is still there with the
// checksum recorded when it was written.
//
// The ledger is <folder>/stages.json, rewritten atomically after each stage:
//   {"format": "facerig-stages/1",
//    "stages": {"<stage>": {"inputs": {...}, "inputs_sha256": "<hex>",
//                           "outputs": {"<file relative to folder>": "<sha256 hex>", ...},
//                           "seconds": <the run's wall time, s>}}}
// A stage's `inputs` is a JSON object the caller builds from everything the stage's result depends on:
// the checksums of its input files (upstream outputs, photos, cameras, models), its options, and
// recon's version. An upstream stage that reran and wrote identical files leaves its downstream fresh.
// An unreadable ledger counts as empty (everything reruns; logged), never as an error.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/base/result.h"

namespace facerig::recon {

class StageLedger {
 public:
  // Reads <folder>/stages.json (absent: empty).
  static StageLedger Open(const std::filesystem::path& folder);

  // Empty when `stage` is fresh for `inputs`; else why it must run ("never run", "inputs changed:
  // scan, options", "scan.ply changed", "tu.obj missing").
  std::string WhyStale(const std::string& stage, const nlohmann::json& inputs) const;

  // Forgets `stage` (before it runs: an interrupted run leaves no record) and rewrites the ledger.
  Status Forget(const std::string& stage);
  // Records `stage` done with `inputs` and the checksums of `outputs` (relative to the folder; those
  // that do not exist are left out: optional outputs) and rewrites the ledger.
  Status Record(const std::string& stage, const nlohmann::json& inputs, const std::vector<std::string>& outputs,
                double seconds);

  // The sha256 recorded for `output` of `stage`, or "absent" when the stage did not record it. Current
  // right after the stage was found fresh or recorded, so its files need not be hashed again.
  std::string OutputDigest(const std::string& stage, const std::string& output) const;

  const std::filesystem::path& folder() const { return folder_; }

 private:
  Status Write() const;
  std::filesystem::path folder_;
  nlohmann::json stages_ = nlohmann::json::object();
};

// The sha256 of a file, or "absent" when it does not exist (an optional input).
Result<std::string> FileDigest(const std::filesystem::path& path);

}  // namespace facerig::recon
