#include "rigd/control/protocol.h"

#include <fmt/format.h>

namespace facerig::rigd {
namespace {

// Deepest [ / { nesting outside strings; stops early past the limit.
int MaxDepth(std::string_view s) {
  int depth = 0, max_depth = 0;
  bool in_str = false, esc = false;
  for (char c : s) {
    if (in_str) {
      if (esc) esc = false;
      else if (c == '\\') esc = true;
      else if (c == '"') in_str = false;
      continue;
    }
    if (c == '"') in_str = true;
    else if (c == '[' || c == '{') {
      max_depth = std::max(max_depth, ++depth);
      if (max_depth > kMaxJsonDepth) return max_depth;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return max_depth;
}

bool ValidCommandName(const std::string& s) {
  if (s.empty() || s.size() > 64) return false;
  for (char c : s) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-')) return false;
  }
  return true;
}

}  // namespace

std::string Response::ToLine() const {
  nlohmann::json j = {{"result", result}, {"text", text}, {"arguments", arguments}};
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

Result<Request> ParseRequest(std::string_view line, size_t max_bytes) {
  if (line.size() > max_bytes) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("request of {} bytes is over the {} byte limit",
                                                              line.size(), max_bytes));
  }
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.remove_suffix(1);
  if (line.empty()) return MakeError(ErrorCode::kInvalidArgument, "empty request");
  if (MaxDepth(line) > kMaxJsonDepth) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("JSON nested deeper than {}", kMaxJsonDepth));
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(line);
  } catch (const nlohmann::json::parse_error& e) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("malformed JSON at byte {}", e.byte));
  } catch (const nlohmann::json::exception& e) {
    // out_of_range (a number beyond a double, e.g. 1e400) and the library's other errors.
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("unreadable JSON (error {})", e.id));
  }
  if (!j.is_object()) return MakeError(ErrorCode::kInvalidArgument, "a request must be a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() != "command" && it.key() != "arguments" && it.key() != "token") {
      return MakeError(ErrorCode::kInvalidArgument, fmt::format("unknown member '{}' (command, arguments, token)",
                                                                it.key().substr(0, 64)));
    }
  }
  Request r;
  if (!j.contains("command") || !j["command"].is_string()) {
    return MakeError(ErrorCode::kInvalidArgument, "missing \"command\" (a string)");
  }
  r.command = j["command"].get<std::string>();
  if (!ValidCommandName(r.command)) {
    return MakeError(ErrorCode::kInvalidArgument, "a command name is lower-case letters, digits and '-'");
  }
  if (j.contains("arguments")) {
    if (!j["arguments"].is_object()) return MakeError(ErrorCode::kInvalidArgument, "\"arguments\" must be an object");
    r.arguments = j["arguments"];
  }
  if (j.contains("token")) {
    if (!j["token"].is_string()) return MakeError(ErrorCode::kInvalidArgument, "\"token\" must be a string");
    r.token = j["token"].get<std::string>();
  }
  return r;
}

Result<Response> ParseResponse(std::string_view line) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(line);
  } catch (const nlohmann::json::parse_error& e) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("rigd sent malformed JSON at byte {}", e.byte));
  } catch (const nlohmann::json::exception& e) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("rigd sent unreadable JSON (error {})", e.id));
  }
  if (!j.is_object() || !j.contains("result") || !j["result"].is_number_integer()) {
    return MakeError(ErrorCode::kCorrupt, "rigd sent a reply without a result code");
  }
  Response r;
  r.result = j["result"].get<int>();
  if (j.contains("text") && j["text"].is_string()) r.text = j["text"].get<std::string>();
  if (j.contains("arguments")) r.arguments = j["arguments"];
  return r;
}

Result<std::string> ArgString(const nlohmann::json& a, const std::string& key, std::optional<std::string> def) {
  if (!a.contains(key)) {
    if (def) return *def;
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("missing argument '{}'", key));
  }
  if (!a[key].is_string()) return MakeError(ErrorCode::kInvalidArgument, fmt::format("argument '{}' must be a string", key));
  return a[key].get<std::string>();
}

Result<int64_t> ArgInt(const nlohmann::json& a, const std::string& key, std::optional<int64_t> def, int64_t min,
                       int64_t max) {
  if (!a.contains(key)) {
    if (def) return *def;
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("missing argument '{}'", key));
  }
  if (!a[key].is_number_integer()) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("argument '{}' must be an integer", key));
  }
  int64_t v = a[key].get<int64_t>();
  if (v < min || v > max) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("argument '{}' must be in [{}, {}]", key, min, max));
  }
  return v;
}

Result<bool> ArgBool(const nlohmann::json& a, const std::string& key, std::optional<bool> def) {
  if (!a.contains(key)) {
    if (def) return *def;
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("missing argument '{}'", key));
  }
  if (!a[key].is_boolean()) return MakeError(ErrorCode::kInvalidArgument, fmt::format("argument '{}' must be true or false", key));
  return a[key].get<bool>();
}

CommandRegistry::CommandRegistry() {
  Register("list-commands", "the commands this daemon knows", [this](const nlohmann::json&) {
    nlohmann::json names = nlohmann::json::array();
    nlohmann::json help = nlohmann::json::object();
    for (const auto& [n, h] : List()) {
      names.push_back(n);
      help[n] = h;
    }
    return Response::Ok(fmt::format("{} commands", names.size()), {{"commands", names}, {"help", help}});
  });
}

void CommandRegistry::Register(const std::string& name, const std::string& help, Handler handler, CommandKind kind) {
  std::lock_guard lock(mu_);
  handlers_[name] = {help, std::move(handler), kind};
}

CommandKind CommandRegistry::Kind(const std::string& name) const {
  std::lock_guard lock(mu_);
  auto it = handlers_.find(name);
  return it == handlers_.end() ? CommandKind::kRead : it->second.kind;
}

Response CommandRegistry::Dispatch(const Request& request) const {
  Handler h;
  {
    std::lock_guard lock(mu_);
    auto it = handlers_.find(request.command);
    if (it == handlers_.end()) {
      return {kResultUnsupported, fmt::format("unknown command '{}' (see list-commands)", request.command), {}};
    }
    h = it->second.handler;
  }
  try {
    return h(request.arguments);
  } catch (const std::exception& e) {
    return Response::Error(fmt::format("{}: {}", request.command, e.what()));
  } catch (...) {
    return Response::Error(fmt::format("{}: internal error", request.command));
  }
}

std::vector<std::pair<std::string, std::string>> CommandRegistry::List() const {
  std::lock_guard lock(mu_);
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& [k, v] : handlers_) out.push_back({k, v.help});
  return out;
}

}  // namespace facerig::rigd
