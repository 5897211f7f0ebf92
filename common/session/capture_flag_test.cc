#include "common/session/capture_flag.h"

#include <gtest/gtest.h>

#include "common/session/store.h"

namespace facerig::session {
namespace {

TEST(CaptureFlag, EveryKindRoundTripsWithItsSubjectAndSeverity) {
  int warnings = 0;
  for (int k = 0; k <= static_cast<int>(FlagKind::kJournal); ++k) {
    const auto kind = static_cast<FlagKind>(k);
    CaptureFlag f = SubjectOf(kind) == FlagSubject::kCapture ? CaptureFlag::Capture(kind)
                    : SubjectOf(kind) == FlagSubject::kBus   ? CaptureFlag::Bus(kind, 3)
                                                             : CaptureFlag::Camera(kind, "F03");
    auto back = ParseCaptureFlag(f.ToString());
    ASSERT_TRUE(back.ok()) << f.ToString() << ": " << back.error().ToString();
    EXPECT_EQ(*back, f) << f.ToString();
    EXPECT_EQ(back->kind, kind);  // the table has every kind, each once
    warnings += f.severity() == FlagSeverity::kWarning;
  }
  EXPECT_EQ(warnings, 2);  // spread_unmeasured and slow_bus
  EXPECT_EQ(CaptureFlag::Camera(FlagKind::kFlashMissed, "F03").ToString(), "flash_missed:F03");
  EXPECT_EQ(CaptureFlag::Bus(FlagKind::kSlowBus, 4).ToJson(),
            (nlohmann::json{{"kind", "slow_bus"}, {"bus", 4}, {"severity", "warning"}}));
  EXPECT_EQ(CaptureFlag::Camera(FlagKind::kNoExposure, "S10").ToJson(),
            (nlohmann::json{{"kind", "no_exposure"}, {"camera", "S10"}, {"severity", "defect"}}));
}

TEST(CaptureFlag, ParseRefusesUnknownKindsAndMissingOrExtraSubjects) {
  EXPECT_FALSE(ParseCaptureFlag("spreadx").ok());
  EXPECT_FALSE(ParseCaptureFlag("flash_missed").ok());  // which camera?
  EXPECT_FALSE(ParseCaptureFlag("spread:F03").ok());    // the capture's, not a camera's
  EXPECT_FALSE(ParseCaptureFlag("slow_bus:two").ok());
  EXPECT_NE(ParseCaptureFlag("flash_missed").error().ToString().find("needs the camera or bus"), std::string::npos);
  // Substrings are not kinds: "spread_unmeasured" is a warning, "spread" a defect.
  EXPECT_TRUE(IsWarningFlag("spread_unmeasured"));
  EXPECT_FALSE(IsWarningFlag("spread"));
  EXPECT_TRUE(IsWarningFlag("slow_bus:2"));
  EXPECT_FALSE(IsWarningFlag("slow_bus"));
  EXPECT_FALSE(IsWarningFlag("from_a_newer_rigd:F01"));  // unknown: a defect
}

TEST(CaptureFlag, StatusRuleCountsOnlyDefects) {
  EXPECT_EQ(DeriveCaptureStatus(68, 68, {"spread_unmeasured", "slow_bus:3"}), CaptureStatus::kComplete);
  EXPECT_EQ(DeriveCaptureStatus(68, 68, {"slow_bus:3", "flash_missed:F03"}), CaptureStatus::kFlagged);
  EXPECT_EQ(DeriveCaptureStatus(68, 68, {"something_new"}), CaptureStatus::kFlagged);
  EXPECT_EQ(DeriveCaptureStatus(67, 68, {}), CaptureStatus::kFlagged);
  EXPECT_EQ(DeriveCaptureStatus(0, 68, {}), CaptureStatus::kFailed);
  auto details = FlagDetails({"spread", "something_new"});
  ASSERT_EQ(details.size(), 2u);
  EXPECT_EQ(details[0]["severity"], "defect");
  EXPECT_EQ(details[1]["kind"], "something_new");
}

}  // namespace
}  // namespace facerig::session
