// rigctl's work, behind its argument parsing: sends commands to rigd and renders the replies as text
// and tables for operators, or as the raw JSON reply with --json (for scripts).
#pragma once

#include <iostream>
#include <string>

#include <nlohmann/json.hpp>

namespace facerig::rigd {

struct ConsoleOptions {
  std::string address;      // socket path, "unix:PATH" or "tcp:127.0.0.1:PORT"
  std::string token;        // for tcp
  bool json = false;        // print the JSON reply instead of text
  bool yes = false;         // protocol run: no prompts, retake automatically when recommended
  int max_retakes = 3;
};

class Console {
 public:
  Console(ConsoleOptions options, std::istream& in, std::ostream& out, std::ostream& err)
      : opt_(std::move(options)), in_(in), out_(out), err_(err) {}
  // Runs one command; returns the process exit code (0 success or empty, 1 error, 2 unsupported, 3 no rigd).
  int Run(const std::string& command, const nlohmann::json& arguments);
  // Walks the open session's pending expressions (opening one for `subject` if given).
  int RunProtocol(const std::string& subject);

 private:
  void Render(const std::string& command, int result, const std::string& text, const nlohmann::json& args);
  ConsoleOptions opt_;
  std::istream& in_;
  std::ostream& out_;
  std::ostream& err_;
};

// "[########------------]" for done/total.
std::string ProgressBar(int done, int total, int width = 20);

}  // namespace facerig::rigd
