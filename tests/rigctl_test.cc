// rigctl's console against a running rigd (sim rig): prompts, skip/quit, automatic runs, tables, --json.
#include <sstream>

#include "rigd/rigctl/console.h"
#include "tests/daemon_process.h"
#include "tests/sim_rig_fixture.h"

namespace facerig::rigd {
namespace {
namespace fs = std::filesystem;

TEST(Rigctl, ProtocolRunWithPromptsThenAutomaticallyAndTables) {
  fs::path dir = testing::TestDir("rigctl");
  testing::DaemonProcess daemon(testing::WriteSimConfig(dir), dir / "state");
  daemon.Start();
  ConsoleOptions o;
  o.address = daemon.socket();
  std::istringstream no_input;
  std::ostringstream out, err;
  {
    Console c(o, no_input, out, err);
    EXPECT_EQ(c.Run("subject-add", {{"subject", "S0500"}, {"consent", "research"}}), 0) << err.str();
    EXPECT_EQ(c.Run("calibrate-lag", {{"shots", 2}}), 0) << err.str();
  }
  // Interactive: capture the first expression, skip the second, quit at the third.
  std::istringstream answers("\ns\nq\n");
  std::ostringstream pout, perr;
  Console interactive(o, answers, pout, perr);
  EXPECT_EQ(interactive.RunProtocol("S0500"), 1);
  EXPECT_NE(pout.str().find("next: neutral"), std::string::npos) << pout.str();
  EXPECT_NE(pout.str().find("neutral take 1: complete"), std::string::npos) << pout.str();
  EXPECT_NE(pout.str().find("next: smile"), std::string::npos);
  EXPECT_NE(pout.str().find("stopped; the session stays open"), std::string::npos);
  // Automatic: the remaining 19 (smile included), no prompts.
  ConsoleOptions yes = o;
  yes.yes = true;
  std::ostringstream yout, yerr;
  Console automatic(yes, no_input, yout, yerr);
  EXPECT_EQ(automatic.RunProtocol(""), 0) << yout.str() << yerr.str();
  EXPECT_NE(yout.str().find("protocol: 20/20 expressions complete"), std::string::npos) << yout.str();
  EXPECT_NE(yout.str().find("[####################] 20/20"), std::string::npos);
  // Tables and --json.
  std::ostringstream tout, terr;
  Console(o, no_input, tout, terr).Run("cameras", {{"refresh", true}});
  int rows = 0;
  std::istringstream lines(tout.str());
  for (std::string l; std::getline(lines, l);) rows += l.rfind("F", 0) == 0 || l.rfind("S", 0) == 0;
  EXPECT_EQ(rows, 68) << tout.str();
  ConsoleOptions js = o;
  js.json = true;
  std::ostringstream jout, jerr;
  EXPECT_EQ(Console(js, no_input, jout, jerr).Run("status", {}), 0);
  auto j = nlohmann::json::parse(jout.str());
  // Every take (a retake included, if one was recommended) and the 2 calibration shots: 68 images each.
  int verified = j["arguments"]["images"]["verified"].get<int>();
  EXPECT_EQ(verified % 68, 0);
  EXPECT_GE(verified, (20 + 2) * 68);
  // Errors are exit codes with text on stderr.
  std::ostringstream eout, eerr;
  EXPECT_EQ(Console(o, no_input, eout, eerr).Run("capture", {{"expression", "smile"}}), 1);
  EXPECT_NE(eerr.str().find("use retake"), std::string::npos) << eerr.str();
  ConsoleOptions nowhere = o;
  nowhere.address = (dir / "nope.sock").string();
  std::ostringstream nout, nerr;
  EXPECT_EQ(Console(nowhere, no_input, nout, nerr).Run("status", {}), 3);
  EXPECT_NE(nerr.str().find("cannot reach rigd"), std::string::npos);
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(), 0);
}

}  // namespace
}  // namespace facerig::rigd
