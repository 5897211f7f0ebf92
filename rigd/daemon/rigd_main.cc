// rigd: the capture daemon. Parses arguments and runs rigd/daemon.
#include <CLI/CLI.hpp>

#include "rigd/daemon/daemon.h"
#if FACERIG_SIM_BACKEND
#include "rigd/sim/sim_backend.h"
#endif

int main(int argc, char** argv) {
  CLI::App app{"rigd: capture daemon of the facerig 68-camera rig"};
  facerig::rigd::DaemonArgs args;
  std::string config = "/etc/facerig/rigd.json", state = "/var/lib/rigd";
  app.add_option("-c,--config", config, "rigd config (JSON with comments)")->capture_default_str();
  app.add_option("-s,--state-dir", state, "state folder: database, sessions, socket (relative config paths)")
      ->capture_default_str();
  app.add_option("--log-level", args.log_level, "trace, debug, info, warn, error")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  // The plug-in backends this build links (each one's single hook), before the config is read.
#if FACERIG_SIM_BACKEND
  facerig::rigd::RegisterSimBackend();
#endif
  args.config = config;
  args.state_dir = state;
  return facerig::rigd::RunDaemon(args);
}
