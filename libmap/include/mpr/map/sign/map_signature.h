// Signed route maps: who made a map, checked before any HDF5 code touches the file.
//
// A surveyor signs a finished map file with an Ed25519 private key (RFC 8032, through OpenSSL).
// The signature is a detached text file beside the map, SignaturePath(map) = "<map>.sig", so
// the map file itself stays a plain HDF5 file that every HDF5 tool reads unchanged, and the
// signature covers every byte of it (nothing is excluded, as a user block inside the file
// would have to exclude itself). Format, one "key value" per line:
//   mpr-map-signature 1
//   algorithm ed25519
//   key_id <16 hex: the first 8 bytes of SHA-256 of the raw 32-byte public key>
//   public_key <64 hex: the raw public key>
//   file_size <bytes of the map file>
//   file_sha256 <64 hex: SHA-256 of the whole map file>
//   signature <128 hex: Ed25519 signature of the message below>
// Signed message: the ASCII bytes "mpr-map-signature 1\n" followed by the 32 raw bytes of the
// file's SHA-256 (the file is hashed in a stream, so a map of any size is signed and checked
// in constant memory).
//
// A device configures a trusted key set (PEM public keys). With a non-empty set, a map is
// accepted only if its .sig exists, parses, names a key of the set, that key's signature over
// the file's current SHA-256 verifies, and the size and hash match. The check reads the map as
// plain bytes; HDF5 opens it only afterwards (ReadOptions::trusted_keys in map_reader.h). The
// file must not be replaced between the check and the open (a writer with access to the map's
// folder during that time is outside what this protects against).
//
// Thread-safety: every function is reentrant (no shared state).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"

namespace mpr::map {

/// A raw Ed25519 public key (RFC 8032), 32 bytes.
using Ed25519PublicKey = std::array<uint8_t, 32>;

/// The keys whose signatures a reader accepts. Empty = no signature check at all.
struct TrustedKeys {
  std::vector<Ed25519PublicKey> keys;
  std::vector<std::string> sources;  ///< Where each key came from ("keys.pem#2"), for messages.

  bool empty() const { return keys.empty(); }
};

/// "<map_path>.sig".
std::string SignaturePath(const std::string& map_path);

/// 16 lowercase hex characters naming a key (first 8 bytes of SHA-256 of the raw key).
std::string KeyId(const Ed25519PublicKey& key);

/// Reads every PEM "PUBLIC KEY" block of each file (Ed25519 only; `openssl pkey -pubout`
/// writes them). Errors name the file and the block: unreadable file, a non-Ed25519 key, a
/// file without any key.
Result<TrustedKeys> ReadTrustedKeys(const std::vector<std::string>& paths);

/// What a signature file says (parsed and checked for form, not verified against a key set).
struct MapSignature {
  std::string key_id;
  Ed25519PublicKey public_key{};
  uint64_t file_size = 0;
  std::string file_sha256;  ///< 64 lowercase hex.
  std::array<uint8_t, 64> signature{};
};

/// Reads SignaturePath(map_path): std::nullopt if it does not exist; an error naming the .sig
/// file and line if it is malformed.
Result<std::optional<MapSignature>> ReadMapSignature(const std::string& map_path);

/// Signs the file `map_path` with the Ed25519 private key in the PEM file `private_key_path`
/// (`openssl genpkey -algorithm ed25519`) and writes SignaturePath(map_path) atomically
/// (replacing an older signature). Returns the written signature.
Result<MapSignature> SignMapFile(const std::string& map_path, const std::string& private_key_path);

/// Checks that `private_key_path` holds a PEM Ed25519 private key (so a tool can refuse a bad
/// --sign-key before doing its work). Returns the key's id.
Result<std::string> CheckSigningKey(const std::string& private_key_path);

/// For a tool that has just (re)written `map_path`: signs it when `private_key_path` is set;
/// otherwise removes a signature file left beside it from earlier content (it could only fail
/// verification) and returns std::nullopt.
Result<std::optional<MapSignature>> SignOrUnsignAfterWrite(const std::string& map_path,
                                                           const std::string& private_key_path);

/// Accepts the map iff it carries a valid signature by a key of `trusted` (see the file
/// comment). `trusted` empty = OK without looking. Errors, each naming the map:
/// kNotFound "map.h5: unsigned map (no map.h5.sig) refused: a trusted key set is configured";
/// kMismatch "...: signed by key <id>, which is not in the trusted key set";
/// kCorrupt "...: content differs from what was signed (SHA-256 ...)" (a changed byte) or
/// "...: the Ed25519 signature does not verify" (a changed signature file).
Status VerifyMapFile(const std::string& map_path, const TrustedKeys& trusted);

}  // namespace mpr::map
