// rigd's control protocol, free of sockets (so it can be fuzzed): one JSON object per line.
//   request:  {"command": "capture", "arguments": {"expression": "smile"}, "token": "..."}
//   response: {"result": 0, "text": "smile take 1: complete", "arguments": {...}}
// Result codes as in Kea: 0 success, 1 error, 2 unsupported command, 3 empty (nothing to report).
#pragma once

#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/base/result.h"

namespace facerig::rigd {

constexpr int kResultSuccess = 0;
constexpr int kResultError = 1;
constexpr int kResultUnsupported = 2;
constexpr int kResultEmpty = 3;
constexpr int kMaxJsonDepth = 32;

struct Request {
  std::string command;
  nlohmann::json arguments = nlohmann::json::object();
  std::string token;  // required on TCP connections only
};

struct Response {
  int result = kResultSuccess;
  std::string text;
  nlohmann::json arguments = nlohmann::json::object();
  std::string ToLine() const;  // one line of JSON, '\n'-terminated
  static Response Error(const std::string& text) { return {kResultError, text, nlohmann::json::object()}; }
  static Response Ok(const std::string& text, nlohmann::json args = nlohmann::json::object()) {
    return {kResultSuccess, text, std::move(args)};
  }
};

// Parses one request line (without its '\n'). Refuses lines over `max_bytes`, invalid UTF-8 or JSON,
// nesting deeper than kMaxJsonDepth, non-object documents, a missing or malformed "command" (lower-case
// letters, digits and '-', at most 64), non-object "arguments" and unknown top-level members.
Result<Request> ParseRequest(std::string_view line, size_t max_bytes);
// Parses a response line (for rigctl).
Result<Response> ParseResponse(std::string_view line);

// Typed access to arguments with clear errors ("argument 'expression' must be a string").
Result<std::string> ArgString(const nlohmann::json& args, const std::string& key, std::optional<std::string> def = {});
Result<int64_t> ArgInt(const nlohmann::json& args, const std::string& key, std::optional<int64_t> def, int64_t min,
                       int64_t max);
Result<bool> ArgBool(const nlohmann::json& args, const std::string& key, std::optional<bool> def = {});

// What a command does, which decides where the control server runs it: reads answer at any time (from
// the daemon's state and database) on the read workers; rig commands move hardware, are exclusive
// among themselves and run on their own workers, so neither kind can wait behind the other.
enum class CommandKind { kRead, kRig };

// Command handlers by name.
class CommandRegistry {
 public:
  using Handler = std::function<Response(const nlohmann::json& arguments)>;
  CommandRegistry();
  void Register(const std::string& name, const std::string& help, Handler handler,
                CommandKind kind = CommandKind::kRead);
  // kRead for unknown commands (their reply is immediate).
  CommandKind Kind(const std::string& name) const;
  // Runs the handler; unknown commands give kResultUnsupported, exceptions in handlers an error.
  Response Dispatch(const Request& request) const;
  std::vector<std::pair<std::string, std::string>> List() const;

 private:
  mutable std::mutex mu_;
  struct Entry {
    std::string help;
    Handler handler;
    CommandKind kind = CommandKind::kRead;
  };
  std::map<std::string, Entry> handlers_;
};

}  // namespace facerig::rigd
