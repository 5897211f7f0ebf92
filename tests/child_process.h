// Runs a built binary as a child process (fork + execv, no shell) and collects its exit code and
// everything it wrote to stdout and stderr, for tests of the command-line tools.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace facerig::testing {

struct ChildOutcome {
  int code = -1;       // exit status; -1 when killed by a signal
  std::string output;  // stdout and stderr
};

// `log` receives the output (and is read back); it is overwritten.
inline ChildOutcome RunChild(const std::string& binary, std::vector<std::string> args,
                             const std::filesystem::path& log) {
  args.insert(args.begin(), binary);
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = fork();
  if (pid == 0) {
    FILE* f = std::freopen(log.c_str(), "w", stderr);
    (void)f;
    dup2(fileno(stderr), fileno(stdout));
    execv(argv[0], argv.data());
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, ss.str()};
}

}  // namespace facerig::testing
