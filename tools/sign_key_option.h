// The --sign-key option of the tools that rewrite a map file (mapmerge, maptrim): the output is
// signed as mapsign signs it, or a signature left beside it from earlier content is removed;
// and that removal alone for the tools that rewrite a map in place (RemoveStaleSignature).
// Header-only, so that only the tools including it link map_sign.
#pragma once

#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>

#include <CLI/CLI.hpp>

#include "mpr/map/core/status.h"
#include "mpr/map/sign/map_signature.h"

namespace mpr::tools {

/// Adds --sign-key FILE to `app`, parsed into `*key_path` ("" = not given).
inline void AddSignKeyOption(CLI::App& app, std::string* key_path) {
  app.add_option("--sign-key", *key_path,
                 "Sign the output with this PEM Ed25519 private key (OUT.sig, as mapsign); "
                 "without it a stale OUT.sig is removed");
}

/// Before any work: OK when no key is given or the key can sign; otherwise the error, naming
/// --sign-key.
inline map::Status CheckSignKeyOption(const std::string& key_path) {
  if (key_path.empty()) return map::Status::Ok();
  auto id = map::CheckSigningKey(key_path);
  return id.ok() ? map::Status::Ok() : id.status().WithContext("--sign-key");
}

/// After `output` is written: signs it with `key_path`, or removes a stale signature when no
/// key is given. Returns the id of the key that signed it, "" when unsigned.
inline map::Result<std::string> SignOutput(const std::string& output, const std::string& key_path) {
  auto signature = map::SignOrUnsignAfterWrite(output, key_path);
  if (!signature.ok()) return signature.status();
  return *signature ? (*signature)->key_id : std::string();
}

/// After a tool rewrote `map_path` in place with no key to sign it (mapcalibrate, mapindex,
/// maptune --write): removes the signature left beside it, which the new content could only
/// fail, and says so on stderr (mapsign signs the new content).
inline map::Status RemoveStaleSignature(const std::string& map_path) {
  std::error_code ec;
  const bool had = std::filesystem::exists(map::SignaturePath(map_path), ec);
  auto signature = map::SignOrUnsignAfterWrite(map_path, "");
  if (!signature.ok()) return signature.status();
  if (had) {
    std::fprintf(stderr,
                 "note: removed %s: the map changed, so its old signature could only fail "
                 "(sign it again with mapsign)\n",
                 map::SignaturePath(map_path).c_str());
  }
  return map::Status::Ok();
}

}  // namespace mpr::tools
