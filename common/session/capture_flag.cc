#include "common/session/capture_flag.h"

#include <fmt/format.h>

namespace facerig::session {
namespace {

struct KindInfo {
  FlagKind kind;
  const char* name;
  FlagSubject subject;
  FlagSeverity severity;
};
constexpr FlagSubject kCap = FlagSubject::kCapture, kCam = FlagSubject::kCamera, kBus = FlagSubject::kBus;
constexpr FlagSeverity kWarn = FlagSeverity::kWarning, kDefect = FlagSeverity::kDefect;
constexpr KindInfo kKinds[] = {
    {FlagKind::kSpread, "spread", kCap, kDefect},
    {FlagKind::kSpreadUnmeasured, "spread_unmeasured", kCap, kWarn},
    {FlagKind::kLateRelease, "late_release", kCam, kDefect},
    {FlagKind::kStrobeFailed, "strobe_failed", kCap, kDefect},
    {FlagKind::kDoubleXsync, "double_xsync", kCam, kDefect},
    {FlagKind::kNoExposure, "no_exposure", kCam, kDefect},
    {FlagKind::kFlashMissed, "flash_missed", kCam, kDefect},
    {FlagKind::kInterrupted, "interrupted", kCap, kDefect},
    {FlagKind::kExpected, "expected", kCam, kDefect},
    {FlagKind::kOnCamera, "on_camera", kCam, kDefect},
    {FlagKind::kDownloaded, "downloaded", kCam, kDefect},
    {FlagKind::kMissing, "missing", kCam, kDefect},
    {FlagKind::kCorrupt, "corrupt", kCam, kDefect},
    {FlagKind::kFailed, "failed", kCam, kDefect},
    {FlagKind::kExtra, "extra", kCam, kDefect},
    {FlagKind::kDiskFull, "disk_full", kCap, kDefect},
    {FlagKind::kSlowBus, "slow_bus", kBus, kWarn},
    {FlagKind::kJournal, "journal", kCam, kDefect},
};

const KindInfo& Info(FlagKind kind) {
  for (const KindInfo& k : kKinds) {
    if (k.kind == kind) return k;
  }
  return kKinds[0];  // unreachable: every kind is in the table (capture_flag_test checks it)
}

}  // namespace

const char* FlagKindName(FlagKind kind) { return Info(kind).name; }
FlagSeverity SeverityOf(FlagKind kind) { return Info(kind).severity; }
FlagSubject SubjectOf(FlagKind kind) { return Info(kind).subject; }
FlagSeverity CaptureFlag::severity() const { return SeverityOf(kind); }
FlagSubject CaptureFlag::subject() const { return SubjectOf(kind); }

std::string CaptureFlag::ToString() const {
  return where.empty() ? std::string(FlagKindName(kind)) : fmt::format("{}:{}", FlagKindName(kind), where);
}

nlohmann::json CaptureFlag::ToJson() const {
  nlohmann::json j = {{"kind", FlagKindName(kind)},
                      {"severity", severity() == FlagSeverity::kWarning ? "warning" : "defect"}};
  if (subject() == FlagSubject::kCamera) j["camera"] = where;
  if (subject() == FlagSubject::kBus) j["bus"] = std::stoi(where);
  return j;
}

Result<CaptureFlag> ParseCaptureFlag(std::string_view text) {
  const size_t colon = text.find(':');
  const std::string_view name = text.substr(0, colon);
  const std::string where = colon == std::string_view::npos ? "" : std::string(text.substr(colon + 1));
  for (const KindInfo& k : kKinds) {
    if (name != k.name) continue;
    if ((k.subject == kCap) != where.empty()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       fmt::format("capture flag '{}': {} {}", text, k.name,
                                   k.subject == kCap ? "names no camera or bus" : "needs the camera or bus it names"));
    }
    if (k.subject == kBus && where.find_first_not_of("0123456789") != std::string::npos) {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("capture flag '{}': the bus is a number", text));
    }
    return CaptureFlag{k.kind, where};
  }
  return MakeError(ErrorCode::kInvalidArgument, fmt::format("unknown capture flag '{}'", text));
}

bool IsWarningFlag(std::string_view text) {
  auto f = ParseCaptureFlag(text);
  return f.ok() && f->severity() == FlagSeverity::kWarning;
}

nlohmann::json FlagDetails(const std::vector<std::string>& flags) {
  nlohmann::json out = nlohmann::json::array();
  for (const std::string& s : flags) {
    if (auto f = ParseCaptureFlag(s); f.ok()) {
      out.push_back(f->ToJson());
    } else {
      out.push_back({{"kind", s}, {"severity", "defect"}});  // a kind this rigd does not know
    }
  }
  return out;
}

}  // namespace facerig::session
