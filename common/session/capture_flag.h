// A capture's flags: what its trigger and its download found wrong. Each has a kind, what it names (a
// camera by position, a USB bus by number, or the capture as a whole) and a severity from its kind: a
// defect makes the capture `flagged` (a retake is offered), a warning does not. Stored and sent as
// "kind" or "kind:camera" / "kind:bus" (captures.timing_flags joins them with commas); every producer
// builds them here and every reader parses them here.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "common/base/result.h"

namespace facerig::session {

enum class FlagKind {
  // The trigger's verdict (stored before the download starts).
  kSpread,            // the effective exposure spread is over capture.spread_limit_ms
  kSpreadUnmeasured,  // no exposure feedback: the spread is unknown (warning)
  kLateRelease,       // camera: its release line was set late (host stall)
  kStrobeFailed,      // the strobe line did not fire
  kDoubleXsync,       // camera: two X-sync edges for one release
  kNoExposure,        // camera: no X-sync edge
  kFlashMissed,       // camera: its shutter was not open for the whole flash
  kInterrupted,       // rigd died while firing: the timing is unknown
  // The download's findings (an image not verified is named by its state).
  kExpected,    // camera: no file was taken off the card (resumable)
  kOnCamera,    // camera: the file is on the card, not on disk (resumable)
  kDownloaded,  // camera: on disk, not yet verified (resumable)
  kMissing,     // camera: the body wrote no file
  kCorrupt,     // camera: the file failed its checks (kept as .corrupt)
  kFailed,      // camera: the transfer or the write failed
  kExtra,       // camera: a second file for one trigger (left on the card)
  kDiskFull,    // the host disk reached its reserve
  kSlowBus,     // bus: its transfers ran under download.min_mb_per_s (warning)
  kJournal,     // camera: SQLite could not record its image's state
};
enum class FlagSeverity { kWarning, kDefect };
enum class FlagSubject { kCapture, kCamera, kBus };

struct CaptureFlag {
  FlagKind kind = FlagKind::kSpread;
  std::string where;  // camera position or bus number; empty for the capture

  static CaptureFlag Capture(FlagKind kind) { return {kind, ""}; }
  static CaptureFlag Camera(FlagKind kind, std::string position) { return {kind, std::move(position)}; }
  static CaptureFlag Bus(FlagKind kind, int bus) { return {kind, std::to_string(bus)}; }

  FlagSeverity severity() const;
  FlagSubject subject() const;
  std::string ToString() const;   // "flash_missed:F03"
  nlohmann::json ToJson() const;  // {"kind": "flash_missed", "camera": "F03", "severity": "defect"}
  bool operator==(const CaptureFlag& o) const { return kind == o.kind && where == o.where; }
};

const char* FlagKindName(FlagKind kind);
FlagSeverity SeverityOf(FlagKind kind);
FlagSubject SubjectOf(FlagKind kind);
// "kind" or "kind:where"; an unknown kind, or a camera/bus kind without its subject, is an error.
Result<CaptureFlag> ParseCaptureFlag(std::string_view text);
// Warnings do not make a capture `flagged`; an unparsable flag (a newer rigd's kind) counts as a defect.
bool IsWarningFlag(std::string_view text);
// The flags of stored text ("a,b") that parse, in order (for display, e.g. the flag list of a report).
nlohmann::json FlagDetails(const std::vector<std::string>& flags);

}  // namespace facerig::session
