// Maps JSON pointers ("/cameras/3/serial") to the 1-based line where that member or element starts in
// the source text, so validation errors can name both the field and the line. Accepts // and /* */
// comments like the parser does.
#pragma once

#include <string>
#include <string_view>
#include <unordered_map>

namespace facerig {

class LineIndex {
 public:
  explicit LineIndex(std::string_view text);
  // The line of `pointer`, or of its closest ancestor that is known; 0 if none.
  int LineOf(std::string pointer) const;

 private:
  std::unordered_map<std::string, int> lines_;
};

// Escapes a key for use inside a JSON pointer ("~" -> "~0", "/" -> "~1").
std::string EscapePointerToken(std::string_view key);

}  // namespace facerig
