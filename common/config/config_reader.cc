#include "common/config/config_reader.h"

#include <algorithm>

#include <fmt/format.h>

#include "common/fs/atomic_file.h"

namespace facerig {

Result<ConfigReader> ConfigReader::Load(const std::filesystem::path& file) {
  auto text = ReadFile(file);
  if (!text.ok()) return text.error().WithContext("config");
  FR_ASSIGN_OR_RETURN(ConfigReader r, Parse(std::move(text).value(), file.filename().string()));
  r.base_dir_ = file.parent_path();
  return r;
}

Result<ConfigReader> ConfigReader::Parse(std::string text, std::string source_name) {
  ConfigReader r;
  r.source_ = std::move(source_name);
  try {
    r.doc_ = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/true, /*ignore_comments=*/true);
  } catch (const nlohmann::json::parse_error& e) {
    // Turn the byte offset into line:column.
    size_t pos = std::min<size_t>(e.byte == 0 ? 0 : e.byte - 1, text.size());
    int line = 1 + static_cast<int>(std::count(text.begin(), text.begin() + pos, '\n'));
    size_t bol = text.rfind('\n', pos == 0 ? 0 : pos - 1);
    size_t col = bol == std::string::npos ? pos + 1 : pos - bol;
    std::string what = e.what();
    auto colon = what.find("syntax error");
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("{}:{}:{}: {}", r.source_, line, col,
                                 colon == std::string::npos ? what : what.substr(colon)));
  }
  if (!r.doc_.is_object()) {
    return MakeError(ErrorCode::kInvalidArgument, r.source_ + ":1: the top level must be an object");
  }
  r.lines_.emplace(text);
  return r;
}

void ConfigReader::Fail(const Node& node, std::string_view key, const std::string& message) {
  std::string path = node.path;
  if (!key.empty()) path += "/" + EscapePointerToken(key);
  int line = lines_ ? lines_->LineOf(path) : 0;
  errors_.push_back(fmt::format("{}:{}: {}: {}", source_, line, path.empty() ? "/" : path, message));
}

Status ConfigReader::Finish() const {
  if (errors_.empty()) return OkStatus();
  std::string msg = fmt::format("{} problem(s) in {}:", errors_.size(), source_);
  for (const auto& e : errors_) msg += "\n  " + e;
  return MakeError(ErrorCode::kInvalidArgument, msg);
}

std::optional<ConfigReader::Node> ConfigReader::Member(const Node& obj, std::string_view key,
                                                       bool required) {
  if (obj.json == nullptr || !obj.json->is_object()) return std::nullopt;
  auto it = obj.json->find(std::string(key));
  if (it == obj.json->end()) {
    if (required) Fail(obj, key, "missing required field");
    return std::nullopt;
  }
  return Node{&*it, obj.path + "/" + EscapePointerToken(key)};
}

std::string ConfigReader::String(const Node& obj, std::string_view key, std::optional<std::string> def) {
  auto m = Member(obj, key, !def.has_value());
  if (!m) return def.value_or("");
  if (!m->json->is_string()) {
    Fail(obj, key, "expected a string");
    return def.value_or("");
  }
  return m->json->get<std::string>();
}

double ConfigReader::Number(const Node& obj, std::string_view key, std::optional<double> def, double min,
                            double max) {
  auto m = Member(obj, key, !def.has_value());
  if (!m) return def.value_or(0.0);
  if (!m->json->is_number()) {
    Fail(obj, key, "expected a number");
    return def.value_or(0.0);
  }
  double v = m->json->get<double>();
  if (v < min || v > max) {
    Fail(obj, key, fmt::format("{} is outside the allowed range [{}, {}]", v, min, max));
  }
  return v;
}

int64_t ConfigReader::Integer(const Node& obj, std::string_view key, std::optional<int64_t> def,
                              int64_t min, int64_t max) {
  auto m = Member(obj, key, !def.has_value());
  if (!m) return def.value_or(0);
  if (!m->json->is_number_integer()) {
    Fail(obj, key, "expected a whole number");
    return def.value_or(0);
  }
  int64_t v = m->json->get<int64_t>();
  if (v < min || v > max) {
    Fail(obj, key, fmt::format("{} is outside the allowed range [{}, {}]", v, min, max));
  }
  return v;
}

bool ConfigReader::Bool(const Node& obj, std::string_view key, std::optional<bool> def) {
  auto m = Member(obj, key, !def.has_value());
  if (!m) return def.value_or(false);
  if (!m->json->is_boolean()) {
    Fail(obj, key, "expected true or false");
    return def.value_or(false);
  }
  return m->json->get<bool>();
}

std::string ConfigReader::Enum(const Node& obj, std::string_view key, const std::vector<std::string>& allowed,
                               std::optional<std::string> def) {
  size_t had_errors = errors_.size();
  std::string v = String(obj, key, def);
  if (errors_.size() != had_errors) return v;
  if (std::find(allowed.begin(), allowed.end(), v) == allowed.end()) {
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
    Fail(obj, key, fmt::format("'{}' is not one of: {}", v, list));
  }
  return v;
}

std::optional<ConfigReader::Node> ConfigReader::Object(const Node& obj, std::string_view key,
                                                       bool required) {
  auto m = Member(obj, key, required);
  if (!m) return std::nullopt;
  if (!m->json->is_object()) {
    Fail(obj, key, "expected an object");
    return std::nullopt;
  }
  return m;
}

std::vector<ConfigReader::Node> ConfigReader::Array(const Node& obj, std::string_view key, bool required) {
  std::vector<Node> out;
  auto m = Member(obj, key, required);
  if (!m) return out;
  if (!m->json->is_array()) {
    Fail(obj, key, "expected an array");
    return out;
  }
  for (size_t i = 0; i < m->json->size(); ++i) {
    out.push_back(Node{&(*m->json)[i], m->path + "/" + std::to_string(i)});
  }
  return out;
}

void ConfigReader::KnownKeys(const Node& obj, std::initializer_list<std::string_view> keys) {
  KnownKeys(obj, std::vector<std::string_view>(keys));
}

void ConfigReader::KnownKeys(const Node& obj, const std::vector<std::string_view>& keys) {
  if (obj.json == nullptr || !obj.json->is_object()) return;
  for (auto it = obj.json->begin(); it != obj.json->end(); ++it) {
    if (std::find(keys.begin(), keys.end(), it.key()) == keys.end()) {
      Fail(obj, it.key(), "unknown field (misspelt?)");
    }
  }
}

std::filesystem::path ResolveConfigPath(const std::filesystem::path& base, const std::string& p) {
  std::filesystem::path path(p);
  return path.is_absolute() ? path : (base / path).lexically_normal();
}

}  // namespace facerig
