// Validated reading of JSON config files (comments allowed). Every problem is collected with its file,
// line and JSON pointer, e.g. "rig-sim.json:37: /cameras/3/release/offset: 70 is above the maximum 63",
// and Finish() returns them all at once, so an operator fixes a file in one pass.
//
// Usage:
//   FR_ASSIGN_OR_RETURN(ConfigReader r, ConfigReader::Load(path));
//   auto root = r.Root();
//   r.KnownKeys(root, {"name", "cameras"});
//   std::string name = r.String(root, "name");
//   FR_RETURN_IF_ERROR(r.Finish());
#pragma once

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/base/result.h"
#include "common/config/line_index.h"

namespace facerig {

// `p` as written in a config file: absolute as is, else relative to `base` (normalised).
std::filesystem::path ResolveConfigPath(const std::filesystem::path& base, const std::string& p);

class ConfigReader {
 public:
  // A position in the document: the JSON value and its pointer.
  struct Node {
    const nlohmann::json* json = nullptr;
    std::string path;
  };

  static Result<ConfigReader> Load(const std::filesystem::path& file);
  static Result<ConfigReader> Parse(std::string text, std::string source_name);

  Node Root() const { return Node{&doc_, ""}; }
  const std::string& source_name() const { return source_; }
  // The folder of the file (for resolving relative paths in it); empty for Parse().
  const std::filesystem::path& base_dir() const { return base_dir_; }

  // Typed members of object `obj`. A missing member without a default, a wrong type or a value out of
  // range records an error and returns the default (or a zero value).
  std::string String(const Node& obj, std::string_view key, std::optional<std::string> def = {});
  double Number(const Node& obj, std::string_view key, std::optional<double> def = {},
                double min = -1e300, double max = 1e300);
  int64_t Integer(const Node& obj, std::string_view key, std::optional<int64_t> def = {},
                  int64_t min = INT64_MIN, int64_t max = INT64_MAX);
  bool Bool(const Node& obj, std::string_view key, std::optional<bool> def = {});
  // One of `allowed` (e.g. a backend name).
  std::string Enum(const Node& obj, std::string_view key, const std::vector<std::string>& allowed,
                   std::optional<std::string> def = {});
  // A nested object; nullopt (and an error if `required`) when missing.
  std::optional<Node> Object(const Node& obj, std::string_view key, bool required = true);
  // The elements of an array member; empty (and an error if `required`) when missing.
  std::vector<Node> Array(const Node& obj, std::string_view key, bool required = true);
  // Records an error for every member of `obj` not in `keys` (catches typos).
  void KnownKeys(const Node& obj, std::initializer_list<std::string_view> keys);
  void KnownKeys(const Node& obj, const std::vector<std::string_view>& keys);

  // Records an error at `node` (and member `key`, if given).
  void Fail(const Node& node, std::string_view key, const std::string& message);
  bool has_errors() const { return !errors_.empty(); }
  const std::vector<std::string>& errors() const { return errors_; }
  // kInvalidArgument listing every recorded error, one per line; ok if none.
  Status Finish() const;

 private:
  ConfigReader() = default;
  std::optional<Node> Member(const Node& obj, std::string_view key, bool required);

  std::string source_;
  std::filesystem::path base_dir_;
  nlohmann::json doc_;
  std::optional<LineIndex> lines_;
  std::vector<std::string> errors_;
};

}  // namespace facerig
