// The stage ledger decides what a resumed `recon session` skips: a stage is fresh only for the same
// inputs with every recorded output present and unchanged.
#include "recon/session/stage_ledger.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "common/fs/atomic_file.h"
#include "common/fs/checksum.h"

namespace facerig::recon {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

fs::path Dir(const std::string& name) {
  fs::path d = fs::path(FACERIG_BINARY_DIR) / "test-tmp" / ("stage_ledger_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(StageLedger, FreshOnlyForTheSameInputsAndUnchangedOutputs) {
  fs::path d = Dir("fresh");
  const json in{{"scan", "abc"}, {"size", 256}};
  {
    StageLedger l = StageLedger::Open(d);
    EXPECT_EQ(l.WhyStale("dpmap", in), "never run");
    ASSERT_TRUE(AtomicWriteFile(d / "dpmap.png", "pixels").ok());
    ASSERT_TRUE(AtomicWriteFile(d / "dpmap.json", "{}").ok());
    // dpmap.exr is optional here: not written, so not recorded.
    ASSERT_TRUE(l.Record("dpmap", in, {"dpmap.png", "dpmap.json", "dpmap.exr"}, 1.5).ok());
    EXPECT_EQ(l.WhyStale("dpmap", in), "");
    // What downstream stages take as this stage's output checksums, without hashing again.
    EXPECT_EQ(l.OutputDigest("dpmap", "dpmap.png"), Sha256Hex("pixels"));
    EXPECT_EQ(l.OutputDigest("dpmap", "dpmap.exr"), "absent");
    EXPECT_EQ(l.OutputDigest("texture", "texture.png"), "absent");
  }
  // Read back from stages.json by a later run.
  StageLedger l = StageLedger::Open(d);
  EXPECT_EQ(l.WhyStale("dpmap", in), "");
  EXPECT_EQ(l.WhyStale("texture", in), "never run");
  // Another input value, a new input, an input gone: each named.
  EXPECT_EQ(l.WhyStale("dpmap", json{{"scan", "abd"}, {"size", 256}}), "inputs changed: scan");
  EXPECT_EQ(l.WhyStale("dpmap", json{{"scan", "abc"}, {"size", 256}, {"scale_mm", 32}}), "inputs changed: scale_mm");
  EXPECT_EQ(l.WhyStale("dpmap", json{{"size", 256}}), "inputs changed: scan");
  // An output rewritten with other bytes, or removed.
  ASSERT_TRUE(AtomicWriteFile(d / "dpmap.png", "other pixels").ok());
  EXPECT_EQ(l.WhyStale("dpmap", in), "dpmap.png changed");
  ASSERT_TRUE(AtomicWriteFile(d / "dpmap.png", "pixels").ok());
  EXPECT_EQ(l.WhyStale("dpmap", in), "");
  fs::remove(d / "dpmap.json");
  EXPECT_EQ(l.WhyStale("dpmap", in), "dpmap.json missing");
  // Forget (a stage about to run) is durable.
  ASSERT_TRUE(l.Forget("dpmap").ok());
  EXPECT_EQ(StageLedger::Open(d).WhyStale("dpmap", in), "never run");
}

TEST(StageLedger, AnUnreadableLedgerMeansEverythingRuns) {
  fs::path d = Dir("corrupt");
  ASSERT_TRUE(AtomicWriteFile(d / "stages.json", "{\"format\": \"facerig-stages/1\", \"stag").ok());
  StageLedger l = StageLedger::Open(d);
  EXPECT_EQ(l.WhyStale("mvs", json::object()), "never run");
  // Another program's JSON is not taken for a ledger.
  ASSERT_TRUE(AtomicWriteFile(d / "stages.json", R"({"stages": {"mvs": {"inputs": {}, "outputs": {}}}})").ok());
  EXPECT_EQ(StageLedger::Open(d).WhyStale("mvs", json::object()), "never run");
  // Recording replaces it with a valid one.
  ASSERT_TRUE(l.Record("mvs", json::object(), {}, 0).ok());
  EXPECT_EQ(StageLedger::Open(d).WhyStale("mvs", json::object()), "");
}

TEST(StageLedger, FileDigestSaysAbsent) {
  fs::path d = Dir("digest");
  EXPECT_EQ(*FileDigest(d / "none"), "absent");
  ASSERT_TRUE(AtomicWriteFile(d / "a", "abc").ok());
  EXPECT_EQ(*FileDigest(d / "a"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

}  // namespace
}  // namespace facerig::recon
