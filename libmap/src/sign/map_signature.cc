#include "mpr/map/sign/map_signature.h"

#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>

#include <filesystem>
#include <memory>
#include <sstream>

#include "mpr/map/core/file_util.h"

namespace mpr::map {
namespace {

constexpr char kHeader[] = "mpr-map-signature 1";
constexpr char kMessagePrefix[] = "mpr-map-signature 1\n";

struct PkeyFree {
  void operator()(EVP_PKEY* p) const { EVP_PKEY_free(p); }
};
struct MdCtxFree {
  void operator()(EVP_MD_CTX* p) const { EVP_MD_CTX_free(p); }
};
struct BioFree {
  void operator()(BIO* p) const { BIO_free(p); }
};
using Pkey = std::unique_ptr<EVP_PKEY, PkeyFree>;

// OpenSSL's reason for the last failure (and clears its queue), for messages.
std::string OpenSslError() {
  unsigned long e = ERR_get_error();
  std::string out = "unknown OpenSSL error";
  if (e != 0) {
    char buf[256];
    ERR_error_string_n(e, buf, sizeof buf);
    out = buf;
  }
  ERR_clear_error();
  return out;
}

std::string Hex(const uint8_t* data, size_t n) {
  static const char* d = "0123456789abcdef";
  std::string s;
  s.reserve(2 * n);
  for (size_t i = 0; i < n; ++i) {
    s += d[data[i] >> 4];
    s += d[data[i] & 15];
  }
  return s;
}

bool FromHex(const std::string& hex, uint8_t* out, size_t n) {
  if (hex.size() != 2 * n) return false;
  auto v = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
  };
  for (size_t i = 0; i < n; ++i) {
    const int hi = v(hex[2 * i]), lo = v(hex[2 * i + 1]);
    if (hi < 0 || lo < 0) return false;
    out[i] = static_cast<uint8_t>(hi * 16 + lo);
  }
  return true;
}

// The signed message for a file hash (64 hex).
std::string Message(const std::string& sha256_hex) {
  std::string m = kMessagePrefix;
  uint8_t raw[32];
  FromHex(sha256_hex, raw, 32);
  m.append(reinterpret_cast<const char*>(raw), 32);
  return m;
}

Result<uint64_t> FileSize(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) {
    if (!std::filesystem::exists(path)) return Status::NotFound(path + ": no such file");
    return Status::IoError(path + ": cannot read its size: " + ec.message());
  }
  return static_cast<uint64_t>(size);
}

}  // namespace

std::string SignaturePath(const std::string& map_path) { return map_path + ".sig"; }

std::string KeyId(const Ed25519PublicKey& key) {
  return Sha256Hex(key.data(), key.size()).substr(0, 16);
}

Result<TrustedKeys> ReadTrustedKeys(const std::vector<std::string>& paths) {
  TrustedKeys out;
  for (const std::string& path : paths) {
    MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
    const std::string begin = "-----BEGIN PUBLIC KEY-----", end = "-----END PUBLIC KEY-----";
    size_t pos = 0;
    int block = 0;
    while ((pos = text.find(begin, pos)) != std::string::npos) {
      ++block;
      const size_t stop = text.find(end, pos);
      if (stop == std::string::npos) {
        return Status::ParseError(path + ": public key block " + std::to_string(block) +
                                  " has no '" + end + "' line");
      }
      const std::string pem = text.substr(pos, stop + end.size() - pos) + "\n";
      pos = stop + end.size();
      std::unique_ptr<BIO, BioFree> bio(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size())));
      Pkey key(PEM_read_bio_PUBKEY(bio.get(), nullptr, nullptr, nullptr));
      if (!key) {
        return Status::ParseError(path + ": public key block " + std::to_string(block) +
                                  " cannot be decoded: " + OpenSslError());
      }
      if (EVP_PKEY_get_id(key.get()) != EVP_PKEY_ED25519) {
        return Status::InvalidArgument(path + ": public key block " + std::to_string(block) +
                                       " is a " + OBJ_nid2sn(EVP_PKEY_get_id(key.get())) +
                                       " key, not Ed25519");
      }
      Ed25519PublicKey raw{};
      size_t len = raw.size();
      if (EVP_PKEY_get_raw_public_key(key.get(), raw.data(), &len) != 1 || len != raw.size()) {
        return Status::Internal(path + ": cannot export public key " + std::to_string(block));
      }
      out.keys.push_back(raw);
      out.sources.push_back(path + "#" + std::to_string(block));
    }
    if (block == 0) {
      return Status::ParseError(path + ": no '" + begin +
                                "' block (expected PEM Ed25519 public "
                                "keys, as `openssl pkey -pubout` writes)");
    }
  }
  return out;
}

Result<std::optional<MapSignature>> ReadMapSignature(const std::string& map_path) {
  const std::string sig_path = SignaturePath(map_path);
  std::error_code ec;
  if (!std::filesystem::exists(sig_path, ec)) return std::optional<MapSignature>();
  MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(sig_path));
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  MapSignature s;
  bool seen[6] = {};
  const char* keys[6] = {"algorithm", "key_id",      "public_key",
                         "file_size", "file_sha256", "signature"};
  auto bad = [&](const std::string& what) {
    return Status::Corrupt(sig_path + ":" + std::to_string(line_no) + ": " + what);
  };
  while (std::getline(in, line)) {
    ++line_no;
    if (line_no == 1) {
      if (line != kHeader)
        return bad("expected '" + std::string(kHeader) + "', got '" + line + "'");
      continue;
    }
    if (line.empty()) continue;
    const size_t sp = line.find(' ');
    const std::string k = line.substr(0, sp),
                      v = sp == std::string::npos ? "" : line.substr(sp + 1);
    int idx = -1;
    for (int i = 0; i < 6; ++i) {
      if (k == keys[i]) idx = i;
    }
    if (idx < 0) return bad("unknown key '" + k + "'");
    if (seen[idx]) return bad("'" + k + "' given twice");
    seen[idx] = true;
    if (k == "algorithm" && v != "ed25519") return bad("algorithm '" + v + "' is not ed25519");
    if (k == "key_id") s.key_id = v;
    if (k == "public_key" && !FromHex(v, s.public_key.data(), 32)) {
      return bad("public_key is not 64 lowercase hex characters");
    }
    if (k == "file_size") {
      if (v.empty() || v.find_first_not_of("0123456789") != std::string::npos || v.size() > 19) {
        return bad("file_size '" + v + "' is not a byte count");
      }
      s.file_size = std::stoull(v);
    }
    if (k == "file_sha256") {
      uint8_t raw[32];
      if (!FromHex(v, raw, 32)) return bad("file_sha256 is not 64 lowercase hex characters");
      s.file_sha256 = v;
    }
    if (k == "signature" && !FromHex(v, s.signature.data(), 64)) {
      return bad("signature is not 128 lowercase hex characters");
    }
  }
  if (line_no == 0) return Status::Corrupt(sig_path + ": empty signature file");
  for (int i = 0; i < 6; ++i) {
    if (!seen[i]) return Status::Corrupt(sig_path + ": no '" + keys[i] + "' line");
  }
  if (s.key_id != KeyId(s.public_key)) {
    return Status::Corrupt(sig_path + ": key_id " + s.key_id + " does not name public_key (" +
                           KeyId(s.public_key) + ")");
  }
  return std::optional<MapSignature>(s);
}

namespace {

Result<Pkey> ReadPrivateKey(const std::string& private_key_path) {
  MPR_ASSIGN_OR_RETURN(std::string pem, ReadFileToString(private_key_path));
  std::unique_ptr<BIO, BioFree> bio(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size())));
  // No passphrase prompt (a tool must never wait on the terminal): encrypted keys fail.
  auto no_passphrase = [](char*, int, int, void*) { return 0; };
  Pkey key(PEM_read_bio_PrivateKey(bio.get(), nullptr, no_passphrase, nullptr));
  if (!key) {
    return Status::ParseError(private_key_path + ": not a PEM private key: " + OpenSslError());
  }
  if (EVP_PKEY_get_id(key.get()) != EVP_PKEY_ED25519) {
    return Status::InvalidArgument(private_key_path + ": a " +
                                   std::string(OBJ_nid2sn(EVP_PKEY_get_id(key.get()))) +
                                   " key, not Ed25519 (openssl genpkey -algorithm ed25519)");
  }
  return Result<Pkey>(std::move(key));
}

}  // namespace

Result<std::string> CheckSigningKey(const std::string& private_key_path) {
  MPR_ASSIGN_OR_RETURN(Pkey key, ReadPrivateKey(private_key_path));
  Ed25519PublicKey pub{};
  size_t len = pub.size();
  if (EVP_PKEY_get_raw_public_key(key.get(), pub.data(), &len) != 1) {
    return Status::Internal(private_key_path + ": cannot derive the public key: " + OpenSslError());
  }
  return KeyId(pub);
}

Result<std::optional<MapSignature>> SignOrUnsignAfterWrite(const std::string& map_path,
                                                           const std::string& private_key_path) {
  if (!private_key_path.empty()) {
    MPR_ASSIGN_OR_RETURN(MapSignature s, SignMapFile(map_path, private_key_path));
    return std::optional<MapSignature>(s);
  }
  std::error_code ec;
  std::filesystem::remove(SignaturePath(map_path), ec);
  if (ec) return Status::IoError(SignaturePath(map_path) + ": cannot remove: " + ec.message());
  return std::optional<MapSignature>();
}

Result<MapSignature> SignMapFile(const std::string& map_path, const std::string& private_key_path) {
  MPR_ASSIGN_OR_RETURN(Pkey key, ReadPrivateKey(private_key_path));
  MapSignature s;
  size_t len = s.public_key.size();
  if (EVP_PKEY_get_raw_public_key(key.get(), s.public_key.data(), &len) != 1) {
    return Status::Internal(private_key_path + ": cannot derive the public key: " + OpenSslError());
  }
  s.key_id = KeyId(s.public_key);
  MPR_ASSIGN_OR_RETURN(s.file_size, FileSize(map_path));
  MPR_ASSIGN_OR_RETURN(s.file_sha256, Sha256File(map_path));
  const std::string msg = Message(s.file_sha256);
  std::unique_ptr<EVP_MD_CTX, MdCtxFree> ctx(EVP_MD_CTX_new());
  size_t sig_len = s.signature.size();
  if (!ctx || EVP_DigestSignInit(ctx.get(), nullptr, nullptr, nullptr, key.get()) != 1 ||
      EVP_DigestSign(ctx.get(), s.signature.data(), &sig_len,
                     reinterpret_cast<const unsigned char*>(msg.data()), msg.size()) != 1 ||
      sig_len != s.signature.size()) {
    return Status::Internal(map_path + ": Ed25519 signing failed: " + OpenSslError());
  }
  std::string text = std::string(kHeader) + "\nalgorithm ed25519\nkey_id " + s.key_id +
                     "\npublic_key " + Hex(s.public_key.data(), 32) + "\nfile_size " +
                     std::to_string(s.file_size) + "\nfile_sha256 " + s.file_sha256 +
                     "\nsignature " + Hex(s.signature.data(), 64) + "\n";
  MPR_RETURN_IF_ERROR(WriteFileAtomically(SignaturePath(map_path), text));
  return s;
}

Status VerifyMapFile(const std::string& map_path, const TrustedKeys& trusted) {
  if (trusted.empty()) return Status::Ok();
  MPR_ASSIGN_OR_RETURN(const uint64_t size, FileSize(map_path));
  MPR_ASSIGN_OR_RETURN(std::optional<MapSignature> sig, ReadMapSignature(map_path));
  if (!sig) {
    return Status::NotFound(map_path + ": unsigned map (no " + SignaturePath(map_path) +
                            ") refused: a trusted key set is configured");
  }
  bool known = false;
  for (const Ed25519PublicKey& k : trusted.keys) known = known || k == sig->public_key;
  if (!known) {
    return Status::Mismatch(map_path + ": signed by key " + sig->key_id +
                            ", which is not in the trusted key set");
  }
  if (size != sig->file_size) {
    return Status::Corrupt(map_path + ": content differs from what was signed (" +
                           std::to_string(size) + " bytes, signed " +
                           std::to_string(sig->file_size) + ")");
  }
  MPR_ASSIGN_OR_RETURN(const std::string sha, Sha256File(map_path));
  if (sha != sig->file_sha256) {
    return Status::Corrupt(map_path + ": content differs from what was signed (SHA-256 " + sha +
                           ", signed " + sig->file_sha256 + ")");
  }
  Pkey key(EVP_PKEY_new_raw_public_key(EVP_PKEY_ED25519, nullptr, sig->public_key.data(), 32));
  std::unique_ptr<EVP_MD_CTX, MdCtxFree> ctx(EVP_MD_CTX_new());
  const std::string msg = Message(sha);
  if (!key || !ctx || EVP_DigestVerifyInit(ctx.get(), nullptr, nullptr, nullptr, key.get()) != 1) {
    return Status::Internal(map_path + ": Ed25519 verification could not start: " + OpenSslError());
  }
  if (EVP_DigestVerify(ctx.get(), sig->signature.data(), sig->signature.size(),
                       reinterpret_cast<const unsigned char*>(msg.data()), msg.size()) != 1) {
    ERR_clear_error();
    return Status::Corrupt(map_path + ": the Ed25519 signature in " + SignaturePath(map_path) +
                           " does not verify with key " + sig->key_id);
  }
  return Status::Ok();
}

}  // namespace mpr::map
