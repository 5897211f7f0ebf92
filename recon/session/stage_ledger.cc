#include "recon/session/stage_ledger.h"

#include <fmt/format.h>

#include "common/base/log.h"
#include "common/fs/atomic_file.h"
#include "common/fs/checksum.h"

namespace facerig::recon {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
constexpr const char* kFormat = "facerig-stages/1";
fs::path LedgerPath(const fs::path& folder) { return folder / "stages.json"; }
}  // namespace

StageLedger StageLedger::Open(const fs::path& folder) {
  StageLedger l;
  l.folder_ = folder;
  std::error_code ec;
  if (!fs::exists(LedgerPath(folder), ec)) return l;
  auto text = ReadFile(LedgerPath(folder));
  try {
    if (!text.ok()) throw std::runtime_error(text.error().ToString());
    json j = json::parse(*text);
    if (j.value("format", "") != kFormat || !j.contains("stages") || !j["stages"].is_object())
      throw std::runtime_error("not a " + std::string(kFormat) + " ledger");
    l.stages_ = j["stages"];
  } catch (const std::exception& e) {
    Logger("recon.session")
        ->warn("{}: unreadable ({}); every stage of this capture runs again", LedgerPath(folder).string(), e.what());
  }
  return l;
}

std::string StageLedger::WhyStale(const std::string& stage, const json& inputs) const {
  if (!stages_.contains(stage)) return "never run";
  const json& s = stages_[stage];
  if (!s.contains("inputs") || !s.contains("outputs") || !s["outputs"].is_object()) return "record incomplete";
  if (s["inputs"] != inputs) {
    std::vector<std::string> changed;
    const json& old = s["inputs"];
    if (inputs.is_object() && old.is_object()) {
      for (const auto& [k, v] : inputs.items())
        if (!old.contains(k) || old[k] != v) changed.push_back(k);
      for (const auto& [k, v] : old.items())
        if (!inputs.contains(k)) changed.push_back(k);
    }
    return changed.empty() ? "inputs changed" : fmt::format("inputs changed: {}", fmt::join(changed, ", "));
  }
  for (const auto& [name, sha] : s["outputs"].items()) {
    std::error_code ec;
    if (!fs::exists(folder_ / name, ec)) return name + " missing";
    auto d = Sha256File(folder_ / name);
    if (!d.ok() || !sha.is_string() || *d != sha.get<std::string>()) return name + " changed";
  }
  return "";
}

std::string StageLedger::OutputDigest(const std::string& stage, const std::string& output) const {
  if (!stages_.contains(stage)) return "absent";
  const json& out = stages_[stage].value("outputs", json::object());
  return out.contains(output) && out[output].is_string() ? out[output].get<std::string>() : "absent";
}

Status StageLedger::Forget(const std::string& stage) {
  if (!stages_.contains(stage)) return OkStatus();
  stages_.erase(stage);
  return Write();
}

Status StageLedger::Record(const std::string& stage, const json& inputs, const std::vector<std::string>& outputs,
                           double seconds) {
  json out = json::object();
  for (const auto& name : outputs) {
    std::error_code ec;
    if (!fs::exists(folder_ / name, ec)) continue;
    FR_ASSIGN_OR_RETURN(std::string sha, Sha256File(folder_ / name));
    out[name] = sha;
  }
  stages_[stage] = {
      {"inputs", inputs}, {"inputs_sha256", Sha256Hex(inputs.dump())}, {"outputs", out}, {"seconds", seconds}};
  return Write();
}

Status StageLedger::Write() const {
  FR_RETURN_IF_ERROR(MakeDirsDurable(folder_));
  json j{{"format", kFormat}, {"stages", stages_}};
  return AtomicWriteFile(LedgerPath(folder_), j.dump(1) + "\n");
}

Result<std::string> FileDigest(const fs::path& path) {
  std::error_code ec;
  if (path.empty() || !fs::exists(path, ec)) return std::string("absent");
  return Sha256File(path);
}

}  // namespace facerig::recon
