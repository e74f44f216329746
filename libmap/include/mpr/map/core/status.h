// Status and Result<T>: expected failures are values, not exceptions (conventions.md, item 7).
//
// Every library function that can fail on user data (missing file, bad field, newer schema,
// vocabulary mismatch, ...) returns a Status or a Result<T>. The message names the file, line,
// object or field at fault, so a tool can print "error: <message>" and exit 1.
#pragma once

#include <optional>
#include <string>
#include <utility>

namespace mpr::map {

/// Broad class of a failure; the message carries the specifics.
enum class StatusCode {
  kOk = 0,
  kInvalidArgument,     ///< A caller-supplied value or option is out of range.
  kNotFound,            ///< A file, object or field does not exist.
  kIoError,             ///< The OS or HDF5 failed to read or write.
  kParseError,          ///< A text file (CSV, manifest, config) is malformed; message has line.
  kCorrupt,             ///< A binary file violates its schema or fails a checksum.
  kUnsupportedVersion,  ///< A map file has a newer major schema version than this build reads.
  kMismatch,            ///< Inputs that must agree do not (channels, vocabularies, zones).
  kCancelled,           ///< The operation was interrupted on request.
  kInternal,            ///< A bug: an invariant of this library was broken.
};

/// Human-readable name of a code ("invalid argument", ...).
const char* StatusCodeName(StatusCode code);

/// Outcome of an operation: OK, or a code with a message. Cheap to copy when OK.
class [[nodiscard]] Status {
 public:
  Status() = default;  ///< OK.
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }
  static Status InvalidArgument(std::string m) {
    return {StatusCode::kInvalidArgument, std::move(m)};
  }
  static Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
  static Status IoError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
  static Status ParseError(std::string m) { return {StatusCode::kParseError, std::move(m)}; }
  static Status Corrupt(std::string m) { return {StatusCode::kCorrupt, std::move(m)}; }
  static Status UnsupportedVersion(std::string m) {
    return {StatusCode::kUnsupportedVersion, std::move(m)};
  }
  static Status Mismatch(std::string m) { return {StatusCode::kMismatch, std::move(m)}; }
  static Status Cancelled(std::string m) { return {StatusCode::kCancelled, std::move(m)}; }
  static Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  /// The message alone (empty when OK).
  const std::string& message() const { return message_; }
  /// "<code name>: <message>", or "ok".
  std::string ToString() const;

  /// Returns a copy whose message is "<context>: <message>" (no-op when OK).
  Status WithContext(const std::string& context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

/// A value or the Status explaining why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}         // NOLINT(google-explicit-constructor)
  Result(Status status) : status_(std::move(status)) {  // NOLINT(google-explicit-constructor)
    if (status_.ok()) status_ = Status::Internal("Result constructed from an OK status");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  /// Precondition: ok().
  const T& value() const& { return *value_; }
  T& value() & { return *value_; }
  T&& value() && { return std::move(*value_); }
  const T& operator*() const& { return *value_; }
  T& operator*() & { return *value_; }
  const T* operator->() const { return &*value_; }
  T* operator->() { return &*value_; }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace mpr::map

/// Returns early from the enclosing function with the status of `expr` if it is not OK.
#define MPR_RETURN_IF_ERROR(expr)              \
  do {                                         \
    ::mpr::map::Status _mpr_status = (expr);   \
    if (!_mpr_status.ok()) return _mpr_status; \
  } while (0)

#define MPR_CONCAT_INNER_(a, b) a##b
#define MPR_CONCAT_(a, b) MPR_CONCAT_INNER_(a, b)
/// `MPR_ASSIGN_OR_RETURN(auto x, Foo());` — unwraps a Result or returns its status.
#define MPR_ASSIGN_OR_RETURN(lhs, rexpr) \
  MPR_ASSIGN_OR_RETURN_IMPL_(MPR_CONCAT_(_mpr_result_, __LINE__), lhs, rexpr)
#define MPR_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, rexpr) \
  auto tmp = (rexpr);                               \
  if (!tmp.ok()) return tmp.status();               \
  lhs = std::move(tmp).value()
