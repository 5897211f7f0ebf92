// Recoverable errors: an Error (code + message) and Result<T>, which holds a value or an Error.
// Unrecoverable programming errors are asserts, not Results.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace facerig {

enum class ErrorCode {
  kInvalidArgument,     // the caller's input is malformed
  kNotFound,            // a named thing does not exist
  kAlreadyExists,       // a unique thing exists already
  kFailedPrecondition,  // the system is not in a state where this works
  kUnavailable,         // a device or service does not answer (may work on retry)
  kTimeout,             // a deadline passed
  kCorrupt,             // data failed a check (checksum, format)
  kResourceExhausted,   // disk, card or queue is full
  kPermissionDenied,    // authentication or file permission
  kIo,                  // an operating-system call failed
  kInternal,            // a bug or an unexpected library failure
};

std::string_view ErrorCodeName(ErrorCode code);

struct Error {
  ErrorCode code = ErrorCode::kInternal;
  std::string message;

  // "timeout: camera 3 did not answer".
  std::string ToString() const;
  // A copy with "context: " put before the message.
  Error WithContext(std::string_view context) const;
};

inline Error MakeError(ErrorCode code, std::string message) { return Error{code, std::move(message)}; }

template <typename T = void>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}  // NOLINT: implicit on purpose
  Result(Error error) : v_(std::move(error)) {}  // NOLINT

  bool ok() const { return v_.index() == 0; }
  explicit operator bool() const { return ok(); }
  T& value() & { return std::get<0>(v_); }
  const T& value() const& { return std::get<0>(v_); }
  T&& value() && { return std::get<0>(std::move(v_)); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  const Error& error() const { return std::get<1>(v_); }
  T value_or(T fallback) const { return ok() ? value() : std::move(fallback); }

 private:
  std::variant<T, Error> v_;
};

template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(Error error) : e_(std::move(error)) {}  // NOLINT
  bool ok() const { return !e_.has_value(); }
  explicit operator bool() const { return ok(); }
  const Error& error() const { return *e_; }

 private:
  std::optional<Error> e_;
};

using Status = Result<void>;
inline Status OkStatus() { return {}; }

}  // namespace facerig

#define FR_CONCAT_INNER(a, b) a##b
#define FR_CONCAT(a, b) FR_CONCAT_INNER(a, b)

// Returns the error of `expr` (a Result) from the enclosing function.
#define FR_RETURN_IF_ERROR(expr)                   \
  do {                                             \
    auto&& fr_status_ = (expr);                    \
    if (!fr_status_.ok()) return fr_status_.error(); \
  } while (0)

// `FR_ASSIGN_OR_RETURN(auto x, F());` declares x from F()'s value or returns its error.
#define FR_ASSIGN_OR_RETURN(lhs, expr) FR_ASSIGN_OR_RETURN_IMPL(FR_CONCAT(fr_result_, __LINE__), lhs, expr)
#define FR_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                             \
  if (!tmp.ok()) return tmp.error();             \
  lhs = std::move(tmp).value()
