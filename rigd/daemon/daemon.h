// rigd's lifetime, as plain steps (Kea-style):
//   1. load and validate the config (a bad file: exit 2 with every problem listed)
//   2. open SQLite (migrations), build the hardware backends
//   3. resume downloads a previous run left unfinished
//   4. register the control commands, open the control socket
//   5. run until SIGTERM/SIGINT; SIGHUP reloads the config (a bad file keeps the old one)
//   6. on SIGTERM: stop taking new files, let the command in flight finish (its remaining images stay
//      journaled as on_camera/expected in SQLite for the next start), close the socket, exit 0
#pragma once

#include <filesystem>
#include <string>

namespace facerig::rigd {

struct DaemonArgs {
  std::filesystem::path config;     // rigd.json
  std::filesystem::path state_dir;  // relative paths in the config resolve here
  std::string log_level = "info";
};

// Runs the daemon in the foreground; returns the process exit code.
int RunDaemon(const DaemonArgs& args);

}  // namespace facerig::rigd
