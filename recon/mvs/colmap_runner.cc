#include "recon/mvs/colmap_runner.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "common/base/time.h"
#include "common/fs/atomic_file.h"

extern char** environ;

namespace facerig::recon {
namespace {

// The executable's path: as given when it contains '/', else the first match on PATH.
std::string Resolve(const std::string& exe) {
  if (exe.find('/') != std::string::npos) return access(exe.c_str(), X_OK) == 0 ? exe : "";
  const char* path = std::getenv("PATH");
  std::stringstream ss(path ? path : "/usr/bin:/bin");
  std::string dir;
  while (std::getline(ss, dir, ':')) {
    if (dir.empty()) continue;
    std::string cand = dir + "/" + exe;
    if (access(cand.c_str(), X_OK) == 0) return cand;
  }
  return "";
}

Error Missing(const std::string& exe) {
  return MakeError(ErrorCode::kNotFound,
                   fmt::format("COLMAP executable '{}' not found; install Debian's colmap (deploy/install-deps.sh) or "
                               "give its path with --colmap",
                               exe));
}

std::string Tail(const std::filesystem::path& log, int lines) {
  auto text = ReadFile(log);
  if (!text.ok()) return "";
  std::vector<std::string> all;
  std::stringstream ss(*text);
  std::string l;
  while (std::getline(ss, l)) all.push_back(l);
  std::string out;
  for (size_t i = all.size() > size_t(lines) ? all.size() - lines : 0; i < all.size(); ++i) out += "\n  " + all[i];
  return out;
}

}  // namespace

Result<ColmapRun> RunColmap(const std::string& executable, const ColmapStep& step, const std::filesystem::path& log) {
  std::string exe = Resolve(executable);
  if (exe.empty()) return Missing(executable);
  std::error_code ec;
  std::filesystem::create_directories(log.parent_path(), ec);
  // glog writes to files under /tmp unless told otherwise: the step's log is its stderr.
  std::vector<std::string> argv_s{exe, step.command, "--log_to_stderr", "1"};
  argv_s.insert(argv_s.end(), step.args.begin(), step.args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);

  // The environment, with OMP_WAIT_POLICY=PASSIVE unless it says otherwise (see colmap_runner.h).
  std::vector<std::string> env_s;
  bool wait_policy = false;
  for (char** e = environ; e && *e; ++e) {
    env_s.emplace_back(*e);
    wait_policy = wait_policy || env_s.back().rfind("OMP_WAIT_POLICY=", 0) == 0;
  }
  if (!wait_policy) env_s.emplace_back("OMP_WAIT_POLICY=PASSIVE");
  std::vector<char*> envp;
  for (auto& e : env_s) envp.push_back(e.data());
  envp.push_back(nullptr);

  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  // Not O_CLOEXEC: fd 1 is the child's stdout (COLMAP prints progress there, glog to stderr).
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0640);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  Stopwatch t;
  pid_t pid = 0;
  int rc = posix_spawn(&pid, exe.c_str(), &fa, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0)
    return MakeError(ErrorCode::kIo, fmt::format("colmap {}: cannot start {}: {}", step.command, exe, strerror(rc)));
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR)
      return MakeError(ErrorCode::kIo, fmt::format("colmap {}: waitpid: {}", step.command, strerror(errno)));
  }
  ColmapRun run;
  run.seconds = t.s();
  run.log = log;
  if (WIFSIGNALED(status))
    return MakeError(ErrorCode::kInternal, fmt::format("colmap {} was killed by signal {} (log {}):{}", step.command,
                                                       WTERMSIG(status), log.string(), Tail(log, 8)));
  if (WEXITSTATUS(status) != 0)
    return MakeError(ErrorCode::kInternal, fmt::format("colmap {} failed with exit status {} (log {}):{}", step.command,
                                                       WEXITSTATUS(status), log.string(), Tail(log, 8)));
  return run;
}

Result<std::string> ColmapVersion(const std::string& executable) {
  std::string exe = Resolve(executable);
  if (exe.empty()) return Missing(executable);
  auto log = std::filesystem::temp_directory_path() / fmt::format("facerig-colmap-version-{}.log", getpid());
  auto run = RunColmap(exe, {"help", {}}, log);
  auto text = ReadFile(log);
  std::filesystem::remove(log);
  if (!run.ok()) return run.error();
  std::string first = text.ok() ? text->substr(0, text->find('\n')) : "";
  return first;
}

}  // namespace facerig::recon
