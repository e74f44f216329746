// map_sign (Ed25519 map signatures) and StripSourcePaths (map_ops): keys made here with
// OpenSSL, files in a temporary folder.
#include "mpr/map/sign/map_signature.h"

#include <openssl/evp.h>
#include <openssl/pem.h>

#include <cstdio>
#include <fstream>
#include <string>

#include <catch2/catch.hpp>

#include "common/test_support.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/ops/map_ops.h"
#include "mpr/map/reader/map_reader.h"

namespace {

using mpr::map::StatusCode;

// Writes a new Ed25519 key pair as PEM files.
void MakeKey(const std::string& priv, const std::string& pub) {
  EVP_PKEY* key = EVP_PKEY_Q_keygen(nullptr, nullptr, "ED25519");
  REQUIRE(key != nullptr);
  FILE* f = std::fopen(priv.c_str(), "w");
  REQUIRE(PEM_write_PrivateKey(f, key, nullptr, nullptr, 0, nullptr, nullptr) == 1);
  std::fclose(f);
  f = std::fopen(pub.c_str(), "w");
  REQUIRE(PEM_write_PUBKEY(f, key) == 1);
  std::fclose(f);
  EVP_PKEY_free(key);
}

void Write(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

std::string Read(const std::string& path) { return *mpr::map::ReadFileToString(path); }

}  // namespace

TEST_CASE("a signed file verifies with its key and with no other", "[sign]") {
  mpr::test::TempDir dir;
  MakeKey(dir.File("a.pem"), dir.File("a.pub"));
  MakeKey(dir.File("b.pem"), dir.File("b.pub"));
  const std::string map = dir.File("m.h5");
  Write(map, std::string("payload\0with zero bytes", 23));
  auto keys_a = mpr::map::ReadTrustedKeys({dir.File("a.pub")});
  auto keys_b = mpr::map::ReadTrustedKeys({dir.File("b.pub")});
  REQUIRE(keys_a.ok());
  REQUIRE(keys_b.ok());

  // Unsigned: refused only when a key set is configured.
  CHECK(mpr::map::VerifyMapFile(map, {}).ok());
  CHECK(mpr::map::VerifyMapFile(map, *keys_a).code() == StatusCode::kNotFound);

  auto sig = mpr::map::SignMapFile(map, dir.File("a.pem"));
  REQUIRE(sig.ok());
  CHECK(sig->key_id == mpr::map::KeyId(keys_a->keys[0]));
  CHECK(sig->key_id.size() == 16);
  CHECK(sig->file_size == 23);
  CHECK(sig->file_sha256 == *mpr::map::Sha256File(map));
  auto read = mpr::map::ReadMapSignature(map);
  REQUIRE(read.ok());
  REQUIRE(read->has_value());
  CHECK((*read)->signature == sig->signature);
  CHECK(mpr::map::VerifyMapFile(map, *keys_a).ok());

  const mpr::map::Status wrong = mpr::map::VerifyMapFile(map, *keys_b);
  CHECK(wrong.code() == StatusCode::kMismatch);
  CHECK_THAT(wrong.message(), Catch::Contains("signed by key " + sig->key_id));
  // Both keys trusted (two files, or one file with two blocks).
  CHECK(mpr::map::VerifyMapFile(map,
                                *mpr::map::ReadTrustedKeys({dir.File("b.pub"), dir.File("a.pub")}))
            .ok());
  Write(dir.File("both.pub"), Read(dir.File("b.pub")) + Read(dir.File("a.pub")));
  auto both = mpr::map::ReadTrustedKeys({dir.File("both.pub")});
  REQUIRE(both.ok());
  CHECK(both->keys.size() == 2);
  CHECK(mpr::map::VerifyMapFile(map, *both).ok());

  // One changed byte; a changed length.
  std::string bytes = Read(map);
  bytes[3] ^= 1;
  Write(map, bytes);
  const mpr::map::Status tampered = mpr::map::VerifyMapFile(map, *keys_a);
  CHECK(tampered.code() == StatusCode::kCorrupt);
  CHECK_THAT(tampered.message(), Catch::Contains("content differs from what was signed"));
  bytes[3] ^= 1;
  Write(map, bytes + "x");
  CHECK_THAT(mpr::map::VerifyMapFile(map, *keys_a).message(),
             Catch::Contains("24 bytes, signed 23"));
  Write(map, bytes);
  CHECK(mpr::map::VerifyMapFile(map, *keys_a).ok());

  // A changed signature: right form, wrong value.
  std::string text = Read(mpr::map::SignaturePath(map));
  const size_t at = text.find("\nsignature ") + 11;
  text[at] = text[at] == '0' ? '1' : '0';
  Write(mpr::map::SignaturePath(map), text);
  CHECK_THAT(mpr::map::VerifyMapFile(map, *keys_a).message(), Catch::Contains("does not verify"));
  // A malformed signature file names its line.
  Write(mpr::map::SignaturePath(map), "mpr-map-signature 1\nalgorithm rsa\n");
  CHECK_THAT(mpr::map::VerifyMapFile(map, *keys_a).message(),
             Catch::Contains("m.h5.sig:2: algorithm 'rsa' is not ed25519"));

  // Re-signing after a rewrite; removal of a stale signature.
  REQUIRE(mpr::map::SignOrUnsignAfterWrite(map, dir.File("b.pem")).ok());
  CHECK(mpr::map::VerifyMapFile(map, *keys_b).ok());
  auto none = mpr::map::SignOrUnsignAfterWrite(map, "");
  REQUIRE(none.ok());
  CHECK(!none->has_value());
  CHECK(!mpr::map::ReadMapSignature(map)->has_value());
}

TEST_CASE("trusted key files and signing keys are checked", "[sign]") {
  mpr::test::TempDir dir;
  Write(dir.File("none.pem"), "no key here\n");
  auto r = mpr::map::ReadTrustedKeys({dir.File("none.pem")});
  CHECK(r.status().code() == StatusCode::kParseError);
  CHECK_THAT(r.status().message(), Catch::Contains("none.pem: no '-----BEGIN PUBLIC KEY-----'"));
  CHECK(mpr::map::ReadTrustedKeys({dir.File("missing.pem")}).status().code() ==
        StatusCode::kNotFound);
  CHECK_THAT(mpr::map::CheckSigningKey(dir.File("none.pem")).status().message(),
             Catch::Contains("not a PEM private key"));
  EVP_PKEY* ec = EVP_PKEY_Q_keygen(nullptr, nullptr, "EC", "P-256");
  REQUIRE(ec != nullptr);
  FILE* f = std::fopen(dir.File("ec.pub").c_str(), "w");
  PEM_write_PUBKEY(f, ec);
  std::fclose(f);
  EVP_PKEY_free(ec);
  CHECK_THAT(mpr::map::ReadTrustedKeys({dir.File("ec.pub")}).status().message(),
             Catch::Contains("not Ed25519"));
}

TEST_CASE("the reader checks the signature before HDF5 opens the file", "[sign]") {
  mpr::test::TempDir dir;
  MakeKey(dir.File("a.pem"), dir.File("a.pub"));
  const std::string path = dir.File("text.h5");
  Write(path, "not an HDF5 file\n");
  REQUIRE(mpr::map::SignMapFile(path, dir.File("a.pem")).ok());
  mpr::map::ReadOptions o;
  o.trusted_keys = *mpr::map::ReadTrustedKeys({dir.File("a.pub")});
  // Signed: the signature passes, HDF5 then refuses the content.
  CHECK_THAT(mpr::map::ReadRouteMap(path, o).status().message(),
             Catch::Contains("not an HDF5 file"));
  // Changed: refused by the signature check; HDF5 never sees it.
  Write(path, "not an HDF5 file!\n");
  const auto r = mpr::map::ReadRouteMap(path, o);
  CHECK_THAT(r.status().message(), Catch::Contains("content differs from what was signed"));
  CHECK_THAT(r.status().message(), !Catch::Contains("HDF5"));
}

TEST_CASE("StripSourcePaths keeps names below the segment folder and every hash", "[sign]") {
  mpr::map::RouteMap m;
  for (int i = 0; i < 3; ++i) {
    mpr::map::MapFrame f;
    f.id = "f" + std::to_string(i);
    f.color_source = "/home/surveyor/walk1/" + std::string(i < 2 ? "left" : "right") + "/" +
                     std::to_string(i) + ".png";
    f.depth_source = i == 0 ? "/home/surveyor/walk1/depth/0.png" : "";
    m.frames.push_back(f);
  }
  m.segments.push_back({"walk1", 0, 3, "/home/surveyor/walk1/list.txt"});
  mpr::map::Provenance p;
  p.inputs.push_back({"traversal", "/home/surveyor/walk1/list.txt", "abc123"});
  p.config = {{"channels", {"gist/color"}},
              {"vocabulary", "/home/surveyor/vocab.h5"},
              {"segment_origins", {{{"source", "/home/surveyor/walk1/list.txt"}}}},
              {"traversals", {"walk1/list.txt"}}};
  p.skipped_frames = {"/home/surveyor/walk1/bad.png: unreadable"};
  m.provenance.push_back(p);
  const mpr::map::StripSummary s = mpr::map::StripSourcePaths(&m);
  CHECK(m.frames[0].color_source == "left/0.png");
  CHECK(m.frames[2].color_source == "right/2.png");
  CHECK(m.frames[0].depth_source == "0.png");  // the only depth image: its file name
  CHECK(m.frames[1].depth_source.empty());
  CHECK(m.segments[0].source == "list.txt");
  CHECK(m.provenance[0].inputs[0].path == "list.txt");
  CHECK(m.provenance[0].inputs[0].sha256 == "abc123");
  CHECK(m.provenance[0].config["channels"][0] == "gist/color");  // not a path
  CHECK(m.provenance[0].config["vocabulary"] == "vocab.h5");
  CHECK(m.provenance[0].config["segment_origins"][0]["source"] == "list.txt");
  CHECK(m.provenance[0].config["traversals"][0] == "walk1/list.txt");  // relative: kept
  CHECK(m.provenance[0].skipped_frames[0] == "bad.png: unreadable");
  CHECK(s.frame_sources == 4);
  CHECK(s.segment_sources == 1);
  // Idempotent.
  const mpr::map::RouteMap once = m;
  const mpr::map::StripSummary again = mpr::map::StripSourcePaths(&m);
  CHECK(again.frame_sources == 0);
  CHECK(m.frames[0].color_source == once.frames[0].color_source);
  CHECK(s.frame_ids == 0);  // "f0".. hold no path.
}

// A map of frames with these ids, in segments of these names and frame counts.
static mpr::map::RouteMap MapOfIds(const std::vector<std::string>& ids,
                                   const std::vector<std::pair<std::string, int64_t>>& segments) {
  mpr::map::RouteMap m;
  for (const std::string& id : ids) {
    mpr::map::MapFrame f;
    f.id = id;
    m.frames.push_back(f);
  }
  int64_t first = 0;
  for (const auto& [name, count] : segments) {
    m.segments.push_back({name, first, count, ""});
    first += count;
  }
  return m;
}

TEST_CASE("StripSourcePaths makes frame ids that hold survey paths relative, keeping them unique",
          "[sign]") {
  CHECK(mpr::map::FrameIdPathStart("/home/s/a.png") == 0);
  CHECK(mpr::map::FrameIdPathStart("walk1//home/s/a.png") == 6);
  CHECK(mpr::map::FrameIdPathStart("walk1/left/a.png") == std::string::npos);
  CHECK(mpr::map::FrameIdPathStart("f0") == std::string::npos);
  // Behind a merge prefix (mapmerge --prefix-ids: "<file stem>:"), also twice merged; after a
  // ':' a letter and ':' are one more prefix, not a drive.
  CHECK(mpr::map::FrameIdPathStart("gp40:/work/gp/day_left/Image000.jpg") == 5);
  CHECK(mpr::map::FrameIdPathStart("a:b:/x/0.png") == 4);
  CHECK(mpr::map::FrameIdPathStart("walk:C:\\survey\\0.png") == 7);
  CHECK(mpr::map::FrameIdPathStart("walk/C:/survey/0.png") == 5);
  CHECK(mpr::map::FrameIdPathStart("C:/survey/0.png") == 0);
  CHECK(mpr::map::FrameIdPathStart("gp40:Image000.jpg") == std::string::npos);
  {
    mpr::map::RouteMap p = MapOfIds(
        {"gp40:/work/gp/left/0.png", "gp40:/work/gp/left/1.png", "eq30:/work/gp/left/0.png"},
        {{"gp40", 2}, {"eq30", 1}});
    CHECK(mpr::map::StripSourcePaths(&p).frame_ids == 3);
    CHECK(p.frames[0].id == "gp40:0.png");
    CHECK(p.frames[1].id == "gp40:1.png");
    CHECK(p.frames[2].id == "eq30:0.png");
  }
  // Two segments (ids behind a segment prefix, as mapbuild gives an absolute image list), one
  // frame with an id of its own.
  mpr::map::RouteMap m = MapOfIds({"walk1//home/s/w1/img/0.png", "walk1//home/s/w1/img/1.png",
                                   "kept-id", "walk2//data/w2/0.png", "walk2//data/w2/1.png"},
                                  {{"walk1", 3}, {"walk2", 2}});
  const mpr::map::StripSummary s = mpr::map::StripSourcePaths(&m);
  CHECK(s.frame_ids == 4);
  CHECK(m.frames[0].id == "walk1/0.png");
  CHECK(m.frames[1].id == "walk1/1.png");
  CHECK(m.frames[2].id == "kept-id");
  CHECK(m.frames[3].id == "walk2/0.png");
  CHECK(m.frames[4].id == "walk2/1.png");
  CHECK(mpr::map::StripSourcePaths(&m).frame_ids == 0);  // Idempotent.
  // Without prefixes the segments' file names coincide: the coinciding segments' ids get the
  // segment's name, and no folder of the survey machine is kept ("home/alice/..." would be).
  mpr::map::RouteMap c = MapOfIds({"/home/alice/w1/img/0.png", "/home/alice/w1/img/1.png",
                                   "/mnt/data/w2/img/0.png", "/mnt/data/w2/img/5.png"},
                                  {{"walk1", 2}, {"walk2", 2}});
  CHECK(mpr::map::StripSourcePaths(&c).frame_ids == 4);
  CHECK(c.frames[0].id == "walk1/0.png");
  CHECK(c.frames[1].id == "walk1/1.png");  // The segment's ids keep one form.
  CHECK(c.frames[2].id == "walk2/0.png");
  CHECK(c.frames[3].id == "walk2/5.png");
  // An untouched id that a stripped one would repeat: the stripped segment gets the prefix.
  mpr::map::RouteMap u =
      MapOfIds({"0.png", "1.png", "/abs/x/0.png", "/abs/x/2.png"}, {{"a", 2}, {"b", 2}});
  const mpr::map::StripSummary us = mpr::map::StripSourcePaths(&u);
  CHECK(us.frame_ids == 2);
  CHECK(us.frame_ids_kept == 0);
  CHECK(u.frames[2].id == "b/0.png");
  CHECK(u.frames[3].id == "b/2.png");
  // A relative name that no other id holds needs no prefix.
  mpr::map::RouteMap free = MapOfIds({"b/0.png", "/abs/x/0.png"}, {{"a", 1}, {"b", 1}});
  CHECK(mpr::map::StripSourcePaths(&free).frame_ids == 1);
  CHECK(free.frames[1].id == "0.png");
  // One that even the segment's name cannot tell apart ("0.png" and "b/0.png" both taken)
  // takes its frame index; kept only if that is taken too, and counted.
  mpr::map::RouteMap k = MapOfIds({"0.png", "b/0.png", "/abs/x/0.png"}, {{"a", 2}, {"b", 1}});
  CHECK(mpr::map::StripSourcePaths(&k).frame_ids == 1);
  CHECK(k.frames[2].id == "b/0.png#2");
  mpr::map::RouteMap k2 =
      MapOfIds({"0.png", "b/0.png", "/abs/x/0.png", "b/0.png#2"}, {{"a", 2}, {"b", 2}});
  const mpr::map::StripSummary ks = mpr::map::StripSourcePaths(&k2);
  CHECK(ks.frame_ids == 0);
  CHECK(ks.frame_ids_kept == 1);
  CHECK(k2.frames[2].id == "/abs/x/0.png");
}
