#include "mpr/match/descriptors/json_params.h"

#include <limits>
#include <type_traits>

namespace mpr::match {
namespace {

using map::Status;

// Converts one JSON element, false when its type does not fit T.
bool Convert(const nlohmann::json& j, int64_t* out) {
  if (!j.is_number_integer()) return false;
  if (j.is_number_unsigned() &&
      j.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
    return false;
  }
  *out = j.get<int64_t>();
  return true;
}

bool Convert(const nlohmann::json& j, int* out) {
  int64_t v = 0;
  if (!Convert(j, &v) || v < std::numeric_limits<int>::min() ||
      v > std::numeric_limits<int>::max()) {
    return false;
  }
  *out = static_cast<int>(v);
  return true;
}

bool Convert(const nlohmann::json& j, double* out) {
  if (!j.is_number()) return false;
  *out = j.get<double>();
  return true;
}

bool Convert(const nlohmann::json& j, float* out) {
  if (!j.is_number()) return false;
  *out = j.get<float>();
  return true;
}

bool Convert(const nlohmann::json& j, bool* out) {
  if (!j.is_boolean()) return false;
  *out = j.get<bool>();
  return true;
}

bool Convert(const nlohmann::json& j, std::string* out) {
  if (!j.is_string()) return false;
  *out = j.get<std::string>();
  return true;
}

// Arrays: *bad is the index of the first element that does not convert (j.size() when `j` is
// not an array at all).
template <typename T>
bool Convert(const nlohmann::json& j, std::vector<T>* out, size_t* bad) {
  *bad = j.size();
  if (!j.is_array()) return false;
  std::vector<T> values(j.size());
  for (size_t i = 0; i < j.size(); ++i) {
    if (!Convert(j[i], &values[i])) {
      *bad = i;
      return false;
    }
  }
  *out = std::move(values);
  return true;
}

template <typename T>
struct IsVector : std::false_type {};
template <typename T>
struct IsVector<std::vector<T>> : std::true_type {};

}  // namespace

Status ParamReader::CheckObject(bool null_is_empty) const {
  if (params_.is_object() || (null_is_empty && params_.is_null())) return Status::Ok();
  return Status::InvalidArgument(what_ + " params must be a JSON object, got " + params_.dump());
}

Status ParamReader::CheckKeys(std::initializer_list<const char*> known) const {
  if (!params_.is_object()) return Status::Ok();
  for (auto it = params_.begin(); it != params_.end(); ++it) {
    bool found = false;
    for (const char* k : known) found = found || it.key() == k;
    if (!found) return Status::InvalidArgument(what_ + ": unknown parameter \"" + it.key() + "\"");
  }
  return Status::Ok();
}

Status ParamReader::Error(const char* key, const std::string& message) const {
  return Status::InvalidArgument(what_ + "." + key + " " + message);
}

template <typename T>
Status ParamReader::ReadAs(const char* key, const char* type_name, T* out) const {
  if (!Has(key)) return Status::Ok();
  const nlohmann::json& value = params_.at(key);
  if constexpr (IsVector<T>::value) {
    size_t bad = 0;
    if (Convert(value, out, &bad)) return Status::Ok();
    std::string where = value.is_array()
                            ? ": element " + std::to_string(bad) + " is " + value[bad].dump()
                            : ", got " + value.dump();
    return Error(key, std::string("must be ") + type_name + where);
  } else {
    if (Convert(value, out)) return Status::Ok();
    return Error(key, std::string("must be ") + type_name + ", got " + value.dump());
  }
}

Status ParamReader::Read(const char* key, int* out) const {
  return ReadAs(key, "a 32-bit integer", out);
}
Status ParamReader::Read(const char* key, int64_t* out) const {
  return ReadAs(key, "an integer", out);
}
Status ParamReader::Read(const char* key, double* out) const {
  return ReadAs(key, "a number", out);
}
Status ParamReader::Read(const char* key, float* out) const { return ReadAs(key, "a number", out); }
Status ParamReader::Read(const char* key, bool* out) const {
  return ReadAs(key, "true or false", out);
}
Status ParamReader::Read(const char* key, std::string* out) const {
  return ReadAs(key, "a string", out);
}
Status ParamReader::Read(const char* key, std::vector<int>* out) const {
  return ReadAs(key, "an array of 32-bit integers", out);
}
Status ParamReader::Read(const char* key, std::vector<int64_t>* out) const {
  return ReadAs(key, "an array of integers", out);
}
Status ParamReader::Read(const char* key, std::vector<double>* out) const {
  return ReadAs(key, "an array of numbers", out);
}
Status ParamReader::Read(const char* key, std::vector<std::string>* out) const {
  return ReadAs(key, "an array of strings", out);
}

}  // namespace mpr::match
