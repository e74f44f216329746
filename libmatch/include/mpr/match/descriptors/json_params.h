// Typed reading of an extractor's parameter object: the "params" JSON stored with a channel in a
// map and accepted from the command line. Every extractor (gist, ldb, orb, cnn) reads its options
// through it, so wrong types, out-of-range integers and unknown keys give the same messages:
//   gist.padding must be an integer, got "x"
//   gist: unknown parameter "paddin"
// A key that is absent leaves the field at its default. Thread-safe (const; no shared state).
#pragma once

#include <cstdint>
#include <initializer_list>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mpr/map/core/status.h"

namespace mpr::match {

class ParamReader {
 public:
  /// `params` is not copied and must outlive the reader. `what` names it in messages ("gist").
  ParamReader(const nlohmann::json& params, std::string what)
      : params_(params), what_(std::move(what)) {}

  /// OK when the parameters are a JSON object (or null, when `null_is_empty`: no parameters).
  map::Status CheckObject(bool null_is_empty = false) const;
  /// OK when every key is one of `known`; else names the first other key.
  map::Status CheckKeys(std::initializer_list<const char*> known) const;
  /// Whether `key` is present.
  bool Has(const char* key) const { return params_.is_object() && params_.contains(key); }

  /// When `key` is present, reads it into *out; otherwise leaves *out as it is. Integers must be
  /// JSON integers within the type's range, floating-point fields any JSON number, vectors JSON
  /// arrays of such elements.
  map::Status Read(const char* key, int* out) const;
  map::Status Read(const char* key, int64_t* out) const;
  map::Status Read(const char* key, double* out) const;
  map::Status Read(const char* key, float* out) const;
  map::Status Read(const char* key, bool* out) const;
  map::Status Read(const char* key, std::string* out) const;
  map::Status Read(const char* key, std::vector<int>* out) const;
  map::Status Read(const char* key, std::vector<int64_t>* out) const;
  map::Status Read(const char* key, std::vector<double>* out) const;
  map::Status Read(const char* key, std::vector<std::string>* out) const;

  /// InvalidArgument "<what>.<key> <message>".
  map::Status Error(const char* key, const std::string& message) const;

 private:
  template <typename T>
  map::Status ReadAs(const char* key, const char* type_name, T* out) const;

  const nlohmann::json& params_;
  std::string what_;
};

}  // namespace mpr::match
