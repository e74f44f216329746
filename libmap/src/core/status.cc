#include "mpr/map/core/status.h"

#include "mpr/map/core/enum_names.h"

namespace mpr::map {

namespace {

constexpr EnumName<StatusCode> kStatusCodeNames[] = {
    {StatusCode::kOk, "ok"},
    {StatusCode::kInvalidArgument, "invalid argument"},
    {StatusCode::kNotFound, "not found"},
    {StatusCode::kIoError, "I/O error"},
    {StatusCode::kParseError, "parse error"},
    {StatusCode::kCorrupt, "corrupt"},
    {StatusCode::kUnsupportedVersion, "unsupported version"},
    {StatusCode::kMismatch, "mismatch"},
    {StatusCode::kCancelled, "cancelled"},
    {StatusCode::kInternal, "internal error"},
};

}  // namespace

const char* StatusCodeName(StatusCode code) { return NameOf(kStatusCodeNames, code, "unknown"); }

std::string Status::ToString() const {
  if (ok()) return "ok";
  return std::string(StatusCodeName(code_)) + ": " + message_;
}

Status Status::WithContext(const std::string& context) const {
  if (ok()) return *this;
  return Status(code_, context + ": " + message_);
}

}  // namespace mpr::map
