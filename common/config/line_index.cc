#include "common/config/line_index.h"

#include <vector>

namespace facerig {

std::string EscapePointerToken(std::string_view key) {
  std::string out;
  for (char c : key) {
    if (c == '~') out += "~0";
    else if (c == '/') out += "~1";
    else out.push_back(c);
  }
  return out;
}

namespace {

struct Frame {
  bool object = false;
  bool expect_key = false;
  std::string key;
  int index = 0;
};

std::string PathOf(const std::vector<Frame>& stack) {
  std::string p;
  for (const Frame& f : stack) p += "/" + (f.object ? EscapePointerToken(f.key) : std::to_string(f.index));
  return p;
}

}  // namespace

LineIndex::LineIndex(std::string_view t) {
  std::vector<Frame> stack;
  int line = 1;
  size_t i = 0;
  lines_[""] = 1;
  auto value_starts = [&] {
    if (!stack.empty()) lines_.emplace(PathOf(stack), line);
  };
  while (i < t.size()) {
    char c = t[i];
    if (c == '\n') {
      ++line;
      ++i;
    } else if (c == '/' && i + 1 < t.size() && t[i + 1] == '/') {
      while (i < t.size() && t[i] != '\n') ++i;
    } else if (c == '/' && i + 1 < t.size() && t[i + 1] == '*') {
      i += 2;
      while (i + 1 < t.size() && !(t[i] == '*' && t[i + 1] == '/')) {
        if (t[i] == '\n') ++line;
        ++i;
      }
      i += 2;
    } else if (c == '"') {
      int start_line = line;
      std::string s;
      ++i;
      while (i < t.size() && t[i] != '"') {
        if (t[i] == '\\' && i + 1 < t.size()) {
          s.push_back(t[i + 1]);
          i += 2;
          continue;
        }
        if (t[i] == '\n') ++line;
        s.push_back(t[i++]);
      }
      ++i;
      if (!stack.empty() && stack.back().object && stack.back().expect_key) {
        stack.back().key = s;
        stack.back().expect_key = false;
        lines_.emplace(PathOf(stack), start_line);
      } else {
        value_starts();
      }
    } else if (c == '{' || c == '[') {
      value_starts();
      Frame f;
      f.object = (c == '{');
      f.expect_key = f.object;
      stack.push_back(f);
      ++i;
    } else if (c == '}' || c == ']') {
      if (!stack.empty()) stack.pop_back();
      ++i;
    } else if (c == ',') {
      if (!stack.empty()) {
        if (stack.back().object) stack.back().expect_key = true;
        else ++stack.back().index;
      }
      ++i;
    } else if (c == ' ' || c == '\t' || c == '\r' || c == ':') {
      ++i;
    } else {
      value_starts();  // number, true, false, null
      while (i < t.size() && t[i] != ',' && t[i] != '}' && t[i] != ']' && t[i] != '\n' && t[i] != ' ') ++i;
    }
  }
}

int LineIndex::LineOf(std::string pointer) const {
  while (true) {
    auto it = lines_.find(pointer);
    if (it != lines_.end()) return it->second;
    if (pointer.empty()) return 0;
    pointer.resize(pointer.rfind('/'));
  }
}

}  // namespace facerig
