// mapsign --key KEY.pem MAP...          sign maps (writes MAP.sig beside each, atomically)
// mapsign --verify --trusted-keys PUB.pem[,...] MAP...   check them as a device would
// Ed25519 through OpenSSL; the format and the rules are in mpr/map/sign/map_signature.h. Thin
// shell over ValidateMapFile (only a valid map is signed), SignMapFile and VerifyMapFile.
#include <cstdio>
#include <string>
#include <vector>

#include "mpr/map/core/file_util.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/sign/map_signature.h"
#include "tool_common.h"

int main(int argc, char** argv) {
  CLI::App app{
      "mapsign: sign route maps with an Ed25519 key (the signature, over every byte of the map "
      "file, goes into MAP.sig beside it), or verify them against a set of trusted public keys. "
      "Make a key pair with: openssl genpkey -algorithm ed25519 -out key.pem && "
      "openssl pkey -in key.pem -pubout -out key.pub.pem"};
  std::vector<std::string> maps, trusted;
  std::string key;
  bool verify = false;
  app.add_option("MAP", maps, "Route map files (.h5)")->required()->check(CLI::ExistingFile);
  auto* key_opt = app.add_option("--key", key, "PEM Ed25519 private key to sign with");
  auto* verify_flag = app.add_flag(
      "--verify", verify, "Verify instead of signing (exit 1 naming the first map refused)");
  app.add_option("--trusted-keys", trusted,
                 "PEM files of the trusted Ed25519 public keys (with --verify)")
      ->delimiter(',')
      ->needs(verify_flag);
  verify_flag->excludes(key_opt);
  app.callback([&]() {
    if (!verify && key.empty()) throw CLI::RequiredError("--key (or --verify)");
    if (verify && trusted.empty()) throw CLI::RequiredError("--trusted-keys");
  });
  return mpr::tools::RunTool(app, argc, argv, [&]() -> int {
    if (verify) {
      auto keys = mpr::map::ReadTrustedKeys(trusted);
      if (!keys.ok()) return mpr::tools::Fail(keys.status());
      for (const std::string& m : maps) {
        const mpr::map::Status s = mpr::map::VerifyMapFile(m, *keys);
        if (!s.ok()) return mpr::tools::Fail(s);
        std::printf("%s: signature valid\n", m.c_str());
      }
      return mpr::tools::kExitOk;
    }
    // Only valid maps are signed: a device trusts what carries a signature, so a file that is
    // not a map, or a damaged one, must not get one. All are checked before any is signed.
    for (const std::string& m : maps) {
      if (mpr::map::Status v = mpr::map::ValidateMapFile(m); !v.ok()) {
        return mpr::tools::Fail(v.WithContext(m + ": not signed (nor any other map given)"));
      }
    }
    for (const std::string& m : maps) {
      auto s = mpr::map::SignMapFile(m, key);
      if (!s.ok()) return mpr::tools::Fail(s.status());
      std::printf("%s: signed by key %s -> %s\n", m.c_str(), s->key_id.c_str(),
                  mpr::map::SignaturePath(m).c_str());
    }
    return mpr::tools::kExitOk;
  });
}
