// Runs the real rigd binary as a child process (posix_spawn, no shell) for end-to-end tests.
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "rigd/control/control_client.h"

extern char** environ;

namespace facerig::rigd::testing {

class DaemonProcess {
 public:
  DaemonProcess(std::filesystem::path config, std::filesystem::path state)
      : config_(std::move(config)), state_(std::move(state)) {}
  ~DaemonProcess() {
    if (pid_ > 0) Signal(SIGKILL), Wait();
  }
  std::string socket() const { return (state_ / "rigd.sock").string(); }

  // Starts rigd and waits until its socket answers; with `signal_when_socket_appears` > 0, sends that
  // signal the moment the socket file exists (before waiting for it to answer).
  void Start(int signal_when_socket_appears = 0) {
    std::string bin = std::string(FACERIG_BINARY_DIR) + "/rigd/daemon/rigd";
    std::vector<std::string> args = {bin, "--config", config_.string(), "--state-dir", state_.string()};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    std::filesystem::create_directories(state_);
    std::string log = (state_.parent_path() / "rigd.log").string();
    posix_spawn_file_actions_addopen(&fa, 2, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    ASSERT_EQ(posix_spawn(&pid_, bin.c_str(), &fa, nullptr, argv.data(), environ), 0);
    posix_spawn_file_actions_destroy(&fa);
    if (signal_when_socket_appears > 0) {
      for (int i = 0; i < 30000 && !std::filesystem::exists(socket()); ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
      Signal(signal_when_socket_appears);
    }
    for (int i = 0; i < 600; ++i) {
      if (auto c = ControlClient::Connect(socket()); c.ok()) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    FAIL() << "rigd did not open its socket; see " << log;
  }
  void Signal(int sig) { ::kill(pid_, sig); }
  pid_t pid() const { return pid_; }
  int Wait() {
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return status;
  }
  std::unique_ptr<ControlClient> Client() {
    auto c = ControlClient::Connect(socket());
    EXPECT_TRUE(c.ok());
    return std::move(c).value();
  }

 private:
  std::filesystem::path config_, state_;
  pid_t pid_ = -1;
};

}  // namespace facerig::rigd::testing
