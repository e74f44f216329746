// Route-map file format: round trips, channel subsets, versions, corruption, atomic writes,
// validation of every invariant.
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

#include <hdf5.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>

#include "common/test_support.h"
#include "map/reader/map_test_util.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/rows_digest.h"

namespace fs = std::filesystem;
using namespace mpr::map;
using mpr::test::MakeRandomMap;
using mpr::test::RandomMapOptions;
using mpr::test::RequireMapsEqual;
using mpr::test::TempDir;

namespace {

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// Frame `a` as read equals frame `b`, field by field (NaN == NaN); with `sources` false a's
// source names must be empty (not read).
void RequireFrameEqual(const MapFrame& a, const MapFrame& b, bool sources) {
  REQUIRE(a.id == b.id);
  REQUIRE(a.color_source == (sources ? b.color_source : ""));
  REQUIRE(a.depth_source == (sources ? b.depth_source : ""));
  REQUIRE(a.infrared_source == (sources ? b.infrared_source : ""));
  REQUIRE(
      (a.timestamp_s == b.timestamp_s || (std::isnan(a.timestamp_s) && std::isnan(b.timestamp_s))));
  REQUIRE(a.gnss_valid() == b.gnss_valid());
  if (b.gnss_valid()) {
    REQUIRE(a.fix.lat_deg == b.fix.lat_deg);
    REQUIRE(a.fix.lon_deg == b.fix.lon_deg);
    REQUIRE(a.easting_m == b.easting_m);
    REQUIRE(a.northing_m == b.northing_m);
  }
  REQUIRE(a.segment == b.segment);
}

// Overwrites a scalar int32 attribute of the root group with the raw HDF5 API.
void SetRootIntAttribute(const std::string& path, const char* name, int32_t value) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  REQUIRE(f >= 0);
  const hid_t a = H5Aopen(f, name, H5P_DEFAULT);
  REQUIRE(a >= 0);
  REQUIRE(H5Awrite(a, H5T_NATIVE_INT32, &value) >= 0);
  H5Aclose(a);
  H5Fclose(f);
}

// Reads the element of `dataset` at `coords` (one per dimension) as `type`, lets `change` alter
// it and writes it back.
template <typename T>
void ChangeElement(const std::string& path, const char* dataset, const std::vector<hsize_t>& coords,
                   hid_t type, const std::function<void(T&)>& change) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  REQUIRE(f >= 0);
  const hid_t d = H5Dopen2(f, dataset, H5P_DEFAULT);
  REQUIRE(d >= 0);
  const hid_t space = H5Dget_space(d);
  H5Sselect_elements(space, H5S_SELECT_SET, 1, coords.data());
  const hsize_t one = 1;
  const hid_t mem = H5Screate_simple(1, &one, nullptr);
  T value{};
  REQUIRE(H5Dread(d, type, mem, space, H5P_DEFAULT, &value) >= 0);
  change(value);
  REQUIRE(H5Dwrite(d, type, mem, space, H5P_DEFAULT, &value) >= 0);
  H5Sclose(mem);
  H5Sclose(space);
  H5Dclose(d);
  H5Fclose(f);
}

// Overwrites element `index` of a 1-D dataset.
template <typename T>
void SetElement(const std::string& path, const char* dataset, hsize_t index, T value, hid_t type) {
  ChangeElement<T>(path, dataset, {index}, type, [&](T& v) { v = value; });
}

// Writes `map` to `path`, reads it back and requires every field to be equal.
void RequireRoundTrip(const RouteMap& map, const std::string& path) {
  const Status written = WriteRouteMap(map, path);
  INFO(written.ToString());
  REQUIRE(written.ok());
  Result<RouteMap> back = ReadRouteMap(path);
  INFO(back.status().ToString());
  REQUIRE(back.ok());
  RequireMapsEqual(map, *back);
}

// Reading the map at `path` fails as corrupt with a message containing each of `parts`.
void RequireReadCorrupt(const std::string& path, const std::vector<std::string>& parts) {
  const Result<RouteMap> r = ReadRouteMap(path);
  INFO(r.status().ToString());
  REQUIRE(r.status().code() == StatusCode::kCorrupt);
  for (const std::string& part : parts) CHECK(Contains(r.status().message(), part));
}

// A change that breaks an invariant of a valid map, and what ValidateRouteMap must then name.
struct Invalidation {
  const char* expect;
  std::function<void(RouteMap&)> mutate;
};

// Each change, applied to a copy of `good`, makes ValidateRouteMap fail as corrupt naming its
// `expect` and `also` ("" = nothing more).
void RequireEachRefused(const RouteMap& good, const std::vector<Invalidation>& cases,
                        const std::string& also = "") {
  for (const Invalidation& c : cases) {
    RouteMap m = good;
    c.mutate(m);
    const Status st = ValidateRouteMap(m);
    INFO("expect '" << c.expect << "', got: " << st.ToString());
    REQUIRE(st.code() == StatusCode::kCorrupt);
    REQUIRE(Contains(st.message(), c.expect));
    REQUIRE(Contains(st.message(), also));
  }
}

// Integer elements of one dataset of a valid map file set to values the reader must refuse.
struct Damage {
  const char* what;     // The section name.
  const char* dataset;  // Absolute HDF5 path of a 1-D integer dataset.
  std::vector<std::pair<hsize_t, int64_t>> elements;  // (index, new value), written in order.
  std::vector<std::string> message_parts;             // What the reader's error must name.
};

// Applies `d` to the map file at `path` (HDF5 converts the values to the dataset's integer
// type; each fits it) and requires the read to fail as Damage says.
void RequireDamageRefused(const std::string& path, const Damage& d) {
  for (const auto& [index, value] : d.elements) {
    SetElement<int64_t>(path, d.dataset, index, value, H5T_NATIVE_INT64);
  }
  RequireReadCorrupt(path, d.message_parts);
}

// File offset and size of the first chunk of a chunked dataset.
std::pair<haddr_t, hsize_t> FirstChunk(const std::string& path, const char* dataset) {
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  REQUIRE(f >= 0);
  const hid_t d = H5Dopen2(f, dataset, H5P_DEFAULT);
  REQUIRE(d >= 0);
  hsize_t offset[2] = {0, 0};
  unsigned filter_mask = 0;
  haddr_t addr = 0;
  hsize_t size = 0;
  const hid_t space = H5Dget_space(d);
  REQUIRE(H5Dget_chunk_info(d, space, 0, offset, &filter_mask, &addr, &size) >= 0);
  H5Sclose(space);
  H5Dclose(d);
  H5Fclose(f);
  return {addr, size};
}

void FlipByte(const std::string& path, uint64_t offset) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  REQUIRE(f.good());
  f.seekg(static_cast<std::streamoff>(offset));
  char c = 0;
  f.read(&c, 1);
  c = static_cast<char>(c ^ 0x5a);
  f.seekp(static_cast<std::streamoff>(offset));
  f.write(&c, 1);
}

std::vector<std::string> DirEntries(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

TEST_CASE("random maps round-trip every field", "[map_io]") {
  TempDir dir;
  int count = 0;
  for (int start = 0; start < 4; ++start) {
    for (uint32_t seed = 1; seed <= 3; ++seed) {
      RandomMapOptions o;
      o.start = start;
      o.segments = 1 + static_cast<int>(seed % 3);
      o.fix_fraction = seed == 2 ? 1.0 : 0.7;
      o.calibration = seed != 3;  // Round trip of the optional null sample too.
      o.ann = seed != 1;          // And of the optional ungated-search graphs.
      const RouteMap map = MakeRandomMap(seed * 100 + start, o);
      REQUIRE(ValidateRouteMap(map).ok());
      const std::string path = dir.File("m" + std::to_string(count++) + ".h5");
      RequireRoundTrip(map, path);
      REQUIRE(ValidateMapFile(path).ok());
    }
  }
  // Only the final files remain (no temporary files).
  REQUIRE(DirEntries(dir.path()).size() == static_cast<size_t>(count));
}

TEST_CASE("embedded networks round-trip, are hash-checked, and maps without them read",
          "[map_io]") {
  TempDir dir;
  RandomMapOptions o;
  o.networks = 3;
  const RouteMap map = MakeRandomMap(77, o);
  REQUIRE(map.networks.size() == 3);
  const std::string path = dir.File("n.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  Result<RouteMap> back = ReadRouteMap(path);
  INFO(back.status().ToString());
  REQUIRE(back.ok());
  RequireMapsEqual(map, *back);
  REQUIRE(ValidateMapFile(path).ok());

  // A map without the group reads with no networks (the group is optional).
  const RouteMap plain = MakeRandomMap(78);
  REQUIRE(WriteRouteMap(plain, dir.File("p.h5")).ok());
  Result<RouteMap> p = ReadRouteMap(dir.File("p.h5"));
  REQUIRE(p.ok());
  REQUIRE(p->networks.empty());

  // One changed byte of a network: the reader names the group and both hashes.
  const EmbeddedNetwork& first = map.networks[0];
  const std::string bytes_path = "/networks/" + first.sha256 + "/bytes";
  SetElement<uint8_t>(path, bytes_path.c_str(), 0, static_cast<uint8_t>(first.bytes[0] ^ 0x5a),
                      H5T_NATIVE_UINT8);
  Result<RouteMap> bad = ReadRouteMap(path);
  REQUIRE(bad.status().code() == StatusCode::kCorrupt);
  REQUIRE(Contains(bad.status().message(), "/networks/" + first.sha256));
  REQUIRE(Contains(bad.status().message(), "SHA-256"));

  // The writer refuses a network whose hash is not its content's.
  RouteMap wrong = map;
  wrong.networks[1].bytes.push_back(1);
  const Status w = WriteRouteMap(wrong, dir.File("w.h5"));
  REQUIRE_FALSE(w.ok());
  REQUIRE(Contains(w.message(), "networks[1]"));
}

TEST_CASE("empty optional parts round-trip", "[map_io]") {
  TempDir dir;
  SECTION("no fixes at all (zone 0, empty grid)") {
    RandomMapOptions o;
    o.fix_fraction = 0.0;
    const RouteMap map = MakeRandomMap(7, o);
    REQUIRE(map.utm_zone == 0);
    REQUIRE(map.grid.frame_index.empty());
    RequireRoundTrip(map, dir.File("nofix.h5"));
  }
  SECTION("no channels, no vocabulary, no provenance") {
    RandomMapOptions o;
    o.dense_f32 = o.dense_u8 = o.bow = o.provenance = false;
    const RouteMap map = MakeRandomMap(8, o);
    RequireRoundTrip(map, dir.File("bare.h5"));
  }
  SECTION("zero frames") {
    RandomMapOptions o;
    o.segments = 0;
    const RouteMap map = MakeRandomMap(9, o);
    REQUIRE(map.frames.empty());
    RequireRoundTrip(map, dir.File("empty.h5"));
    REQUIRE(ValidateMapFile(dir.File("empty.h5")).ok());
  }
  SECTION("all BoW rows empty (zero entries)") {
    RandomMapOptions o;
    o.dense_f32 = o.dense_u8 = false;
    RouteMap map = MakeRandomMap(10, o);
    Channel* bow = map.FindChannel("bow/color");
    REQUIRE(bow != nullptr);
    bow->bow_word.clear();
    bow->bow_weight.clear();
    std::fill(bow->bow_indptr.begin(), bow->bow_indptr.end(), 0);
    RequireRoundTrip(map, dir.File("nobow.h5"));
  }
}

TEST_CASE("a BoW row pointer past the entries is refused before any entry is read", "[map_io]") {
  // First 0 and last the entry count, as required, but a row in between points past the
  // entries: the row before it would read beyond the words (checked in memory, no file).
  RandomMapOptions o;
  o.dense_f32 = o.dense_u8 = false;
  RouteMap map = MakeRandomMap(11, o);
  Channel* bow = map.FindChannel("bow/color");
  REQUIRE(bow != nullptr);
  REQUIRE(bow->bow_indptr.size() >= 3);
  bow->bow_indptr[1] = static_cast<int64_t>(bow->bow_word.size()) + 7;
  const Status st = ValidateRouteMap(map);
  INFO(st.ToString());
  CHECK(st.code() == StatusCode::kCorrupt);
  CHECK(Contains(st.message(), "bow_indptr[1]"));
  CHECK(Contains(st.message(), "exceeds the entry count"));
}

TEST_CASE("channel subsets and header-only reads", "[map_io]") {
  TempDir dir;
  const RouteMap map = MakeRandomMap(21);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());

  ReadOptions one;
  one.channels = {"ldb/infrared"};
  Result<RouteMap> sub = ReadRouteMap(path, one);
  REQUIRE(sub.ok());
  REQUIRE(sub->channels.size() == 1);
  REQUIRE(sub->channels[0].name == "ldb/infrared");
  REQUIRE(sub->channels[0].u8 == map.FindChannel("ldb/infrared")->u8);
  REQUIRE(sub->frames.size() == map.frames.size());
  REQUIRE(sub->vocabulary.node_parent.empty());  // no BoW channel selected
  REQUIRE(sub->vocabulary.fingerprint == map.vocabulary.fingerprint);

  ReadOptions bow;
  bow.channels = {"bow/color", "gist/color"};
  Result<RouteMap> sub2 = ReadRouteMap(path, bow);
  REQUIRE(sub2.ok());
  REQUIRE(sub2->channels.size() == 2);
  REQUIRE(sub2->channels[0].name == "gist/color");  // file order, not request order
  mpr::test::RequireVocabulariesEqual(sub2->vocabulary, map.vocabulary);

  ReadOptions unknown;
  unknown.channels = {"cnn/depth"};
  Result<RouteMap> bad = ReadRouteMap(path, unknown);
  REQUIRE_FALSE(bad.ok());
  REQUIRE(bad.status().code() == StatusCode::kNotFound);
  REQUIRE(Contains(bad.status().message(), "cnn/depth"));
  REQUIRE(Contains(bad.status().message(), "gist/color"));

  ReadOptions twice;
  twice.channels = {"gist/color", "gist/color"};
  REQUIRE(ReadRouteMap(path, twice).status().code() == StatusCode::kInvalidArgument);

  ReadOptions headers;
  headers.load_descriptors = false;
  Result<RouteMap> h = ReadRouteMap(path, headers);
  REQUIRE(h.ok());
  REQUIRE(h->channels.size() == map.channels.size());
  for (size_t c = 0; c < map.channels.size(); ++c) {
    REQUIRE(h->channels[c].name == map.channels[c].name);
    REQUIRE(h->channels[c].dimension == map.channels[c].dimension);
    REQUIRE(h->channels[c].params == map.channels[c].params);
    REQUIRE(h->channels[c].f32.empty());
    REQUIRE(h->channels[c].u8.empty());
    REQUIRE(h->channels[c].bow_indptr.empty());
  }
  REQUIRE(h->grid.frame_index == map.grid.frame_index);
  REQUIRE(h->frames.size() == map.frames.size());
}

TEST_CASE("frame blocks and frame-less headers", "[map_io]") {
  TempDir dir;
  const RouteMap map = MakeRandomMap(22);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  const int64_t n = static_cast<int64_t>(map.frames.size());
  REQUIRE(n >= 3);

  // Any block of frames is the same slice of the whole read, field by field.
  for (const auto& [first, count] :
       std::vector<std::pair<int64_t, int64_t>>{{0, n}, {1, n - 2}, {n - 1, 1}, {n, 0}, {0, 0}}) {
    Result<std::vector<MapFrame>> block = ReadFrameRows(path, first, count);
    REQUIRE(block.ok());
    REQUIRE(static_cast<int64_t>(block->size()) == count);
    for (int64_t i = 0; i < count; ++i) {
      RequireFrameEqual((*block)[static_cast<size_t>(i)],
                        map.frames[static_cast<size_t>(first + i)], true);
    }
  }
  Result<std::vector<MapFrame>> outside = ReadFrameRows(path, n - 1, 2);
  REQUIRE(outside.status().code() == StatusCode::kInvalidArgument);
  REQUIRE(Contains(outside.status().message(), "outside"));
  REQUIRE(ReadFrameRows(path, -1, 1).status().code() == StatusCode::kInvalidArgument);

  // A header without frames: segments (checked against the stored count), channel headers,
  // matcher and provenance; no frames, grid or calibration sample.
  ReadOptions header;
  header.load_descriptors = false;
  header.load_frames = false;
  Result<RouteMap> h = ReadRouteMap(path, header);
  REQUIRE(h.ok());
  REQUIRE(h->frames.empty());
  REQUIRE(h->grid.frame_index.empty());
  REQUIRE(h->calibration.empty());
  REQUIRE(h->segments.size() == map.segments.size());
  int64_t covered = 0;
  for (const Segment& seg : h->segments) covered += seg.frame_count;
  REQUIRE(covered == n);
  REQUIRE(h->channels.size() == map.channels.size());
  REQUIRE(h->provenance.size() == map.provenance.size());

  header.load_descriptors = true;
  Result<RouteMap> rows_without_frames = ReadRouteMap(path, header);
  REQUIRE(rows_without_frames.status().code() == StatusCode::kInvalidArgument);
  REQUIRE(Contains(rows_without_frames.status().message(), "load_frames"));
}

TEST_CASE("frame sink: the frames block by block, in order, with or without sources", "[map_io]") {
  TempDir dir;
  RandomMapOptions o;
  o.segments = 2;
  o.min_frames = o.max_frames = 40000;  // two sink blocks and a short third
  o.dense_f32 = false;
  o.bow = false;
  const RouteMap map = MakeRandomMap(31, o);
  const int64_t n = static_cast<int64_t>(map.frames.size());
  REQUIRE(n > kFrameSinkBlockRows);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  Result<RouteMap> whole = ReadRouteMap(path);
  REQUIRE(whole.ok());

  for (bool sources : {true, false}) {
    INFO("frame_sources = " << sources);
    ReadOptions read;
    read.frame_sources = sources;
    std::vector<MapFrame> got;
    std::vector<int64_t> firsts;
    read.frame_sink = [&](int64_t first, int64_t total, std::vector<MapFrame>* block) {
      REQUIRE(total == n);
      REQUIRE(first == static_cast<int64_t>(got.size()));
      REQUIRE(!block->empty());
      REQUIRE(static_cast<int64_t>(block->size()) <= kFrameSinkBlockRows);
      firsts.push_back(first);
      for (MapFrame& f : *block) got.push_back(std::move(f));
      return Status::Ok();
    };
    Result<RouteMap> r = ReadRouteMap(path, read);
    REQUIRE(r.ok());
    REQUIRE(r->frames.empty());  // handed to the sink, not kept
    REQUIRE(firsts == std::vector<int64_t>{0, kFrameSinkBlockRows});
    REQUIRE(static_cast<int64_t>(got.size()) == n);
    // Everything else is read as without a sink.
    REQUIRE(r->grid.frame_index == whole->grid.frame_index);
    REQUIRE(r->segments.size() == whole->segments.size());
    REQUIRE(r->channels.size() == whole->channels.size());
    REQUIRE(r->channels[0].u8 == whole->channels[0].u8);
    for (int64_t j = 0; j < n; ++j) {
      RequireFrameEqual(got[static_cast<size_t>(j)], whole->frames[static_cast<size_t>(j)],
                        sources);
    }
  }
  // Without the sink, frame_sources = false empties the sources of the kept frames only.
  ReadOptions no_sources;
  no_sources.frame_sources = false;
  Result<RouteMap> bare = ReadRouteMap(path, no_sources);
  REQUIRE(bare.ok());
  REQUIRE(bare->frames.size() == whole->frames.size());
  REQUIRE(bare->frames[5].id == whole->frames[5].id);
  REQUIRE(bare->frames[5].color_source.empty());
  REQUIRE(!whole->frames[5].color_source.empty());

  // A sink's error ends the read with that status.
  ReadOptions failing;
  int calls = 0;
  failing.frame_sink = [&](int64_t first, int64_t, std::vector<MapFrame>*) {
    ++calls;
    return first > 0 ? Status::Internal("sink full at " + std::to_string(first)) : Status::Ok();
  };
  Result<RouteMap> failed = ReadRouteMap(path, failing);
  REQUIRE(failed.status().code() == StatusCode::kInternal);
  REQUIRE(Contains(failed.status().message(), "sink full at 65536"));
  REQUIRE(calls == 2);

  // A sink needs the frames to be read.
  ReadOptions bad;
  bad.load_descriptors = false;
  bad.load_frames = false;
  bad.frame_sink = [](int64_t, int64_t, std::vector<MapFrame>*) { return Status::Ok(); };
  Result<RouteMap> refused = ReadRouteMap(path, bad);
  REQUIRE(refused.status().code() == StatusCode::kInvalidArgument);
  REQUIRE(Contains(refused.status().message(), "frame_sink"));
}

TEST_CASE("a damaged source-name dataset is refused even when the sources are not read",
          "[map_io]") {
  TempDir dir;
  const RouteMap map = MakeRandomMap(23);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  REQUIRE(f >= 0);
  REQUIRE(H5Ldelete(f, "/frames/depth_source", H5P_DEFAULT) >= 0);
  H5Fclose(f);
  ReadOptions read;
  read.frame_sources = false;
  Result<RouteMap> r = ReadRouteMap(path, read);
  REQUIRE(r.status().code() == StatusCode::kCorrupt);
  REQUIRE(Contains(r.status().message(), "depth_source"));
}

TEST_CASE("versions: newer major refused, newer minor read", "[map_io]") {
  TempDir dir;
  const RouteMap map = MakeRandomMap(31);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  Result<std::pair<int, int>> v = ReadMapSchemaVersion(path);
  REQUIRE(v.ok());
  REQUIRE(*v == std::make_pair(kSchemaVersionMajor, kSchemaVersionMinor));

  SetRootIntAttribute(path, "schema_version_minor", 7);
  Result<RouteMap> minor = ReadRouteMap(path);
  INFO(minor.status().ToString());
  REQUIRE(minor.ok());
  RequireMapsEqual(map, *minor);

  SetRootIntAttribute(path, "schema_version_major", kSchemaVersionMajor + 1);
  Result<RouteMap> major = ReadRouteMap(path);
  REQUIRE_FALSE(major.ok());
  REQUIRE(major.status().code() == StatusCode::kUnsupportedVersion);
  const std::string& m = major.status().message();
  INFO(m);
  REQUIRE(Contains(m, path));
  REQUIRE(Contains(m, std::to_string(kSchemaVersionMajor + 1) + ".7"));
  REQUIRE(
      Contains(m, std::to_string(kSchemaVersionMajor) + "." + std::to_string(kSchemaVersionMinor)));
  REQUIRE(ValidateMapFile(path).code() == StatusCode::kUnsupportedVersion);
}

TEST_CASE("missing, foreign and truncated files give clear errors", "[map_io]") {
  TempDir dir;
  Result<RouteMap> missing = ReadRouteMap(dir.File("nope.h5"));
  REQUIRE(missing.status().code() == StatusCode::kNotFound);
  REQUIRE(Contains(missing.status().message(), "nope.h5"));

  REQUIRE(WriteFileAtomically(dir.File("text.h5"), "hello, not hdf5\n").ok());
  Result<RouteMap> text = ReadRouteMap(dir.File("text.h5"));
  REQUIRE(text.status().code() == StatusCode::kCorrupt);
  REQUIRE(Contains(text.status().message(), "not an HDF5 file"));

  const RouteMap map = MakeRandomMap(41);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  REQUIRE(WriteVocabularyFile(map.vocabulary, dir.File("v.h5")).ok());
  Result<RouteMap> vocab_as_map = ReadRouteMap(dir.File("v.h5"));
  REQUIRE(vocab_as_map.status().code() == StatusCode::kCorrupt);
  REQUIRE(Contains(vocab_as_map.status().message(), "mpr-vocabulary"));

  const auto size = fs::file_size(path);
  for (double fraction : {0.0, 0.01, 0.3, 0.5, 0.9, 0.999}) {
    const std::string cut = dir.File("cut.h5");
    fs::copy_file(path, cut, fs::copy_options::overwrite_existing);
    fs::resize_file(cut, static_cast<uintmax_t>(size * fraction));
    Result<RouteMap> r = ReadRouteMap(cut);
    INFO("fraction " << fraction << ": " << r.status().ToString());
    REQUIRE_FALSE(r.ok());
    REQUIRE(Contains(r.status().message(), "cut.h5"));
    REQUIRE(ValidateMapFile(cut).code() != StatusCode::kOk);
  }
}

TEST_CASE("a bit-flipped descriptor chunk is a Corrupt error naming the dataset", "[map_io]") {
  TempDir dir;
  const RouteMap map = MakeRandomMap(51);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  const auto [addr, size] = FirstChunk(path, "/channels/gist/color/data");
  REQUIRE(size > 8);
  FlipByte(path, addr + size / 2);

  Result<RouteMap> r = ReadRouteMap(path);
  REQUIRE_FALSE(r.ok());
  INFO(r.status().ToString());
  REQUIRE(r.status().code() == StatusCode::kCorrupt);
  REQUIRE(Contains(r.status().message(), "/channels/gist/color/data"));
  REQUIRE(Contains(r.status().message(), path));
  REQUIRE(ValidateMapFile(path).code() == StatusCode::kCorrupt);

  // Other channels do not touch the damaged dataset: a subset read still works.
  ReadOptions other;
  other.channels = {"ldb/infrared", "bow/color"};
  Result<RouteMap> ok = ReadRouteMap(path, other);
  INFO(ok.status().ToString());
  REQUIRE(ok.ok());
  REQUIRE(ok->channels.size() == 2);

  // Without checksum verification the damaged chunk either fails to inflate (error) or reads
  // as different numbers; it never crashes.
  ReadOptions unchecked;
  unchecked.verify_checksums = false;
  Result<RouteMap> u = ReadRouteMap(path, unchecked);
  if (u.ok()) {
    REQUIRE(u->FindChannel("gist/color")->f32 != map.FindChannel("gist/color")->f32);
  } else {
    REQUIRE(Contains(u.status().message(), "/channels/gist/color/data"));
  }
}

TEST_CASE("reader checks redundant and index fields", "[map_io]") {
  TempDir dir;
  const RouteMap map = MakeRandomMap(61, RandomMapOptions{1, 20, 20, 1.0});
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());  // Afresh for each section.
  const std::vector<Damage> damages = {
      {"gnss_valid disagrees with coordinates",
       "/frames/gnss_valid",
       {{3, 0}},
       {"/frames/gnss_valid", "row 3"}},
      {"segment index out of range", "/frames/segment", {{5, 9}}, {"/frames/segment"}},
      {"BoW word id beyond the vocabulary",
       "/channels/bow/color/word",
       {{0, int64_t{1} << 30}},
       {"/channels/bow/color/word"}},
      {"CSR offsets not monotone",
       "/channels/bow/color/indptr",
       {{2, 0}, {1, 5}},
       {"/channels/bow/color/indptr"}},
      {"grid frame index out of range", "/grid/frame_index", {{0, 1000}}, {"/grid/frame_index"}},
  };
  for (const Damage& d : damages) {
    DYNAMIC_SECTION(d.what) { RequireDamageRefused(path, d); }
  }
  SECTION("UTM moved: reads, but fails validation") {
    SetElement<double>(path, "/frames/easting_m", 4, map.frames[4].easting_m + 3.0,
                       H5T_NATIVE_DOUBLE);
    REQUIRE(ReadRouteMap(path).ok());
    const Status st = ValidateMapFile(path);
    REQUIRE(st.code() == StatusCode::kCorrupt);
    REQUIRE(Contains(st.message(), path));
    REQUIRE(Contains(st.message(), "frames[4]"));
  }
}

TEST_CASE("ungated-search graphs: subsets read, corrupt arrays refused naming the field",
          "[map_io][ann]") {
  TempDir dir;
  RandomMapOptions o{1, 20, 20, 1.0};
  o.ann = true;
  const RouteMap map = MakeRandomMap(62, o);
  REQUIRE(map.ann.size() == 2);  // gist/color and ldb/infrared.
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  SECTION("a channel subset reads only its graph; a header-only read none") {
    ReadOptions ro;
    ro.channels = {"ldb/infrared"};
    Result<RouteMap> r = ReadRouteMap(path, ro);
    REQUIRE(r.ok());
    REQUIRE(r->ann.size() == 1);
    CHECK(r->ann[0].channel == "ldb/infrared");
    ro.channels.clear();
    ro.load_descriptors = false;
    r = ReadRouteMap(path, ro);
    REQUIRE(r.ok());
    CHECK(r->ann.empty());
  }
  const std::vector<Damage> damages = {
      {"a neighbour out of range",
       "/ann/ldb/infrared/neighbors",
       {{3, 1000}},
       {"/ann/ldb/infrared", "neighbors[3] = 1000 is not a frame index"}},
      {"offsets that do not follow the levels",
       "/ann/gist/color/offsets",
       {{1, 1}},
       {"/ann/gist/color", "offsets[1] - offsets[0]"}},
      {"a level out of range",
       "/ann/gist/color/levels",
       {{0, 0}},
       {"levels[0] = 0 is outside 1..64"}},
  };
  for (const Damage& d : damages) {
    DYNAMIC_SECTION(d.what) { RequireDamageRefused(path, d); }
  }
  SECTION("in memory: entry point, max_level, sizes, channel, method") {
    auto bad = [&](auto change, const std::string& part) {
      RouteMap m = map;
      change(m.ann[0]);
      const Status st = ValidateRouteMap(m);
      INFO(st.ToString());
      CHECK(st.code() == StatusCode::kCorrupt);
      CHECK(Contains(st.message(), part));
      CHECK(WriteRouteMap(m, dir.File("bad.h5")).code() == StatusCode::kCorrupt);
    };
    bad([](AnnIndexData& a) { a.max_level += 1; }, "max_level");
    bad([](AnnIndexData& a) { a.entry_point = -1; }, "entry_point = -1");
    bad([](AnnIndexData& a) { a.neighbors.pop_back(); }, "neighbors has");
    bad([](AnnIndexData& a) { a.levels.pop_back(); }, "levels has");
    bad([](AnnIndexData& a) { a.channel = "gist/depth"; }, "no such channel");
    bad([](AnnIndexData& a) { a.method = "ivf"; }, "method 'ivf'");
    bad([](AnnIndexData& a) { a.m = 1; }, "m = 1");
    RouteMap twice = map;
    twice.ann.push_back(twice.ann[0]);
    CHECK(Contains(ValidateRouteMap(twice).message(), "two indices"));
  }
}

// Sets the string attribute `name` of the object at `object` (a group path) to `value` of the
// attribute's own fixed length, or deletes the attribute when `value` is empty.
void SetStringAttribute(const std::string& path, const char* object, const char* name,
                        const std::string& value) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  REQUIRE(f >= 0);
  if (value.empty()) {
    REQUIRE(H5Adelete_by_name(f, object, name, H5P_DEFAULT) >= 0);
  } else {
    // Replaced by a new attribute of the writer's kind (fixed-length UTF-8, NUL-padded).
    REQUIRE(H5Adelete_by_name(f, object, name, H5P_DEFAULT) >= 0);
    const hid_t o = H5Oopen(f, object, H5P_DEFAULT);
    REQUIRE(o >= 0);
    const hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, value.size());
    H5Tset_strpad(t, H5T_STR_NULLPAD);
    H5Tset_cset(t, H5T_CSET_UTF8);
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t a = H5Acreate2(o, name, t, space, H5P_DEFAULT, H5P_DEFAULT);
    REQUIRE(a >= 0);
    REQUIRE(H5Awrite(a, t, value.data()) >= 0);
    H5Aclose(a);
    H5Sclose(space);
    H5Tclose(t);
    H5Oclose(o);
  }
  H5Fclose(f);
}

TEST_CASE("row digests bind each graph to the rows it was built over", "[map_io][ann]") {
  TempDir dir;
  RandomMapOptions o{1, 20, 20, 1.0};
  o.ann = true;
  RouteMap map = MakeRandomMap(62, o);
  for (AnnIndexData& a : map.ann) a.rows_sha256 = ChannelRowsSha256(*map.FindChannel(a.channel));
  const std::string path = dir.File("bound.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  {
    Result<RouteMap> back = ReadRouteMap(path);
    INFO(back.status().ToString());
    REQUIRE(back.ok());
    for (const Channel& c : back->channels) {
      INFO(c.name);
      CHECK(c.rows_sha256 == ChannelRowsSha256(c));
      CHECK(c.rows_sha256 == ChannelRowsSha256(*map.FindChannel(c.name)));
    }
    REQUIRE(back->ann.size() == 2);
    for (const AnnIndexData& a : back->ann) {
      CHECK(a.rows_sha256 == back->FindChannel(a.channel)->rows_sha256);
    }
    REQUIRE(ValidateMapFile(path).ok());
    // Rewritten as read: the same digests, the graphs still bound.
    REQUIRE(WriteRouteMap(*back, dir.File("again.h5")).ok());
    Result<RouteMap> again = ReadRouteMap(dir.File("again.h5"));
    REQUIRE(again.ok());
    CHECK(again->ann[0].rows_sha256 == back->ann[0].rows_sha256);
  }
  SECTION("a graph whose rows changed since it was built is not written") {
    RouteMap m = map;
    m.FindChannel("gist/color")->f32[5] += 1.0f;
    const Status st = WriteRouteMap(m, dir.File("stale.h5"));
    INFO(st.ToString());
    CHECK(st.code() == StatusCode::kInvalidArgument);
    CHECK(Contains(st.message(), "ann 'gist/color': the graph was built over other rows"));
    CHECK_FALSE(fs::exists(dir.File("stale.h5")));
    m.ann[0].rows_sha256.clear();  // Unbound (as a graph read from an older file): written.
    CHECK(WriteRouteMap(m, dir.File("unbound.h5")).ok());
  }
  SECTION("a graph grafted from another map of as many frames is refused when read") {
    RouteMap other = MakeRandomMap(63, o);
    REQUIRE(other.frames.size() == map.frames.size());
    const std::string foreign = ChannelRowsSha256(*other.FindChannel("gist/color"));
    REQUIRE(foreign != map.ann[0].rows_sha256);
    SetStringAttribute(path, "/ann/gist/color", "rows_sha256", foreign);
    RequireReadCorrupt(path, {"ann 'gist/color'", "built over other rows", foreign,
                              "mapindex MAP --channels gist/color builds it again"});
    ReadOptions headers;
    headers.load_descriptors = false;
    CHECK(ReadRouteMap(path, headers).ok());  // Graphs are not read without the rows.
    ReadOptions ldb;
    ldb.channels = {"ldb/infrared"};
    CHECK(ReadRouteMap(path, ldb).ok());  // Nor the graph of a channel not read.
  }
  SECTION("rows changed in the file are found by ValidateMapFile") {
    ChangeElement<float>(path, "/channels/gist/color/data", {3, 2}, H5T_NATIVE_FLOAT,
                         [](float& v) { v += 0.5f; });
    CHECK(ReadRouteMap(path).ok());  // The digests still agree with each other.
    const Status st = ValidateMapFile(path);
    INFO(st.ToString());
    CHECK(st.code() == StatusCode::kCorrupt);
    CHECK(Contains(st.message(), "channel 'gist/color': rows_sha256"));
    CHECK(Contains(st.message(), "does not match its rows"));
  }
  SECTION("files written before the digests: unbound graphs read as they are") {
    SetStringAttribute(path, "/ann/gist/color", "rows_sha256", "");
    Result<RouteMap> r = ReadRouteMap(path);
    REQUIRE(r.ok());
    CHECK(r->ann[0].rows_sha256.empty());
    SetStringAttribute(path, "/ann/ldb/infrared", "rows_sha256", "");
    SetStringAttribute(path, "/channels/gist/color", "rows_sha256", "");
    SetStringAttribute(path, "/channels/ldb/infrared", "rows_sha256", "");
    CHECK(ValidateMapFile(path).ok());  // Nothing to check the rows against.
    // A graph bound to rows its channel does not state is refused.
    const std::string p2 = dir.File("half.h5");
    REQUIRE(WriteRouteMap(map, p2).ok());
    SetStringAttribute(p2, "/channels/ldb/infrared", "rows_sha256", "");
    RequireReadCorrupt(p2, {"/ann/ldb/infrared", "rows_sha256", "carries no digest"});
  }
  SECTION("a malformed digest is refused naming the attribute") {
    SetStringAttribute(path, "/channels/ldb/infrared", "rows_sha256", std::string(64, 'G'));
    RequireReadCorrupt(path, {"/channels/ldb/infrared", "rows_sha256", "64 lowercase hex"});
  }
}

TEST_CASE("writes are atomic", "[map_io]") {
  TempDir dir;
  RouteMap map = MakeRandomMap(71);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  const std::string before = *ReadFileToString(path);

  SECTION("an invalid map leaves the existing file untouched and no temporary") {
    map.frames[2].id = map.frames[1].id;
    const Status st = WriteRouteMap(map, path);
    REQUIRE(st.code() == StatusCode::kCorrupt);
    REQUIRE(Contains(st.message(), "duplicate frame id"));
    REQUIRE(*ReadFileToString(path) == before);
    REQUIRE(DirEntries(dir.path()) == std::vector<std::string>{"m.h5"});
  }
  SECTION("a failing rename (target is a directory) leaves no temporary") {
    fs::create_directory(dir.File("adir"));
    const Status st = WriteRouteMap(map, dir.File("adir"));
    REQUIRE_FALSE(st.ok());
    REQUIRE(fs::is_directory(dir.File("adir")));
    REQUIRE(DirEntries(dir.path()) == (std::vector<std::string>{"adir", "m.h5"}));
  }
  SECTION("a missing directory is an error naming the path") {
    const Status st = WriteRouteMap(map, dir.File("no/such/dir/m.h5"));
    REQUIRE_FALSE(st.ok());
    REQUIRE(Contains(st.message(), "no/such/dir"));
  }
}

TEST_CASE("ValidateRouteMap names the first violation", "[map_io]") {
  const RouteMap good = MakeRandomMap(81, RandomMapOptions{2, 10, 10, 1.0});
  REQUIRE(ValidateRouteMap(good).ok());
  const std::vector<Invalidation> cases = {
      {"duplicate frame id", [](RouteMap& m) { m.frames[3].id = m.frames[0].id; }},
      {"frames[2].id is empty", [](RouteMap& m) { m.frames[2].id.clear(); }},
      {"frames[1]", [](RouteMap& m) { m.frames[1].fix.lat_deg = 95; }},
      {"no fix but UTM",
       [](RouteMap& m) { m.frames[1].fix.lat_deg = m.frames[1].fix.lon_deg = kNaN; }},
      {"m from the projection", [](RouteMap& m) { m.frames[6].northing_m += 0.5; }},
      {"utm_zone", [](RouteMap& m) { m.utm_zone = 0; }},
      {"segments[1].first_frame", [](RouteMap& m) { m.segments[1].first_frame += 1; }},
      {"segments cover", [](RouteMap& m) { m.segments.pop_back(); }},
      {"lies in segment", [](RouteMap& m) { m.frames[12].segment = 0; }},
      {"not L1-normalised",
       [](RouteMap& m) {
         Channel* c = m.FindChannel("bow/color");
         c->bow_weight[c->bow_indptr[0]] *= 2;
       }},
      {"strictly increasing",
       [](RouteMap& m) {
         Channel* c = m.FindChannel("bow/color");
         for (size_t r = 0; r + 1 < c->bow_indptr.size(); ++r) {
           if (c->bow_indptr[r + 1] - c->bow_indptr[r] >= 2) {
             std::swap(c->bow_word[c->bow_indptr[r]], c->bow_word[c->bow_indptr[r] + 1]);
             return;
           }
         }
       }},
      {"holds", [](RouteMap& m) { m.FindChannel("gist/color")->f32.pop_back(); }},
      {"not finite", [](RouteMap& m) { m.FindChannel("gist/color")->f32[5] = NAN; }},
      {"metric hamming needs",
       [](RouteMap& m) { m.FindChannel("ldb/infrared")->element_type = ElementType::kFloat32; }},
      {"vocabulary words", [](RouteMap& m) { m.FindChannel("bow/color")->dimension += 1; }},
      {"fingerprint", [](RouteMap& m) { m.vocabulary.word_idf[0] += 1.0f; }},
      {"vocabulary node", [](RouteMap& m) { m.vocabulary.node_parent[1] = 5; }},
      {"grid index", [](RouteMap& m) { m.grid.frame_index.pop_back(); }},
      {"matcher.threshold", [](RouteMap& m) { m.matcher.threshold = 1.5; }},
      {"matcher.v_max", [](RouteMap& m) { m.matcher.v_max = 0.1; }},
      {"matcher.n_q", [](RouteMap& m) { m.matcher.n_q = 0; }},
      {"matcher.confidence_threshold", [](RouteMap& m) { m.matcher.confidence_threshold = 1.0; }},
      {"matcher.decision_revision = 0 must be >= 1",
       [](RouteMap& m) {
         m.matcher.confidence_threshold = 0.97;
         m.matcher.decision_revision = 0;
       }},
      {"matcher.decision_revision = 13 without a confidence_threshold",
       [](RouteMap& m) {
         m.matcher.confidence_threshold.reset();
         m.matcher.decision_revision = 13;
       }},
      {"not in the map", [](RouteMap& m) { m.matcher.weights["cnn/color"] = 1; }},
      {"duplicate channel name", [](RouteMap& m) { m.channels.push_back(m.channels[0]); }},
      {"image size", [](RouteMap& m) { m.image_width = 0; }},
      {"sha256", [](RouteMap& m) { m.provenance[0].inputs[0].sha256 = "xyz"; }},
  };
  RequireEachRefused(good, cases);
}

TEST_CASE("vocabulary files round-trip", "[map_io]") {
  TempDir dir;
  std::mt19937 rng(5);
  const VocabularyData v = mpr::test::MakeRandomVocabulary(&rng, 5, 3, 32);
  REQUIRE(ValidateVocabulary(v).ok());
  REQUIRE(WriteVocabularyFile(v, dir.File("v.h5")).ok());
  Result<VocabularyData> back = ReadVocabularyFile(dir.File("v.h5"));
  INFO(back.status().ToString());
  REQUIRE(back.ok());
  mpr::test::RequireVocabulariesEqual(v, *back);

  REQUIRE(WriteVocabularyFile(VocabularyData{}, dir.File("empty.h5")).code() ==
          StatusCode::kInvalidArgument);
  VocabularyData bad = v;
  bad.fingerprint = std::string(64, '0');
  REQUIRE(WriteVocabularyFile(bad, dir.File("bad.h5")).code() == StatusCode::kCorrupt);
  REQUIRE_FALSE(fs::exists(dir.File("bad.h5")));

  const RouteMap map = MakeRandomMap(91);
  REQUIRE(WriteRouteMap(map, dir.File("m.h5")).ok());
  Result<VocabularyData> map_as_vocab = ReadVocabularyFile(dir.File("m.h5"));
  REQUIRE(map_as_vocab.status().code() == StatusCode::kCorrupt);
  REQUIRE(Contains(map_as_vocab.status().message(), "mpr-route-map"));
}

TEST_CASE("random single-byte damage anywhere never crashes the reader", "[map_io]") {
  // Every byte region of a file is hit (metadata, strings, chunks, free space); a damaged map
  // must come back as an error or as a map that still validates, never as a crash.
  TempDir dir;
  const RouteMap map = MakeRandomMap(1234);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  const std::string original = *ReadFileToString(path);
  std::mt19937 rng(99);
  int errors = 0;
  for (int trial = 0; trial < 300; ++trial) {
    std::string damaged = original;
    const size_t offset = rng() % damaged.size();
    damaged[offset] = static_cast<char>(damaged[offset] ^ (1 + rng() % 255));
    const std::string file = dir.File("d.h5");
    REQUIRE(WriteFileAtomically(file, damaged).ok());
    const Status st = ValidateMapFile(file);
    if (!st.ok()) {
      ++errors;
      REQUIRE(Contains(st.message(), "d.h5"));
    } else {
      // Undetected damage must not have changed anything the map holds.
      INFO("byte " << offset << " changed without detection");
      Result<RouteMap> back = ReadRouteMap(file);
      REQUIRE(back.ok());
      RequireMapsEqual(map, *back);
    }
  }
  WARN("random damage: " << errors << " of 300 single-byte changes detected; the rest hit "
                         << "bytes the map does not depend on");
  REQUIRE(errors > 0);
}

TEST_CASE("quantised channels round-trip and are validated", "[map_io][quantized]") {
  TempDir dir;
  for (Quantization q : {Quantization::kQ8, Quantization::kQ4}) {
    for (uint32_t seed = 1; seed <= 4; ++seed) {  // Odd and even dimensions.
      INFO("storage " << QuantizationName(q) << " seed " << seed);
      RandomMapOptions o;
      o.gist_storage = q;
      const RouteMap map = MakeRandomMap(900 + seed, o);
      REQUIRE(ValidateRouteMap(map).ok());
      const std::string path = dir.File(std::string(QuantizationName(q)) + std::to_string(seed));
      REQUIRE(WriteRouteMap(map, path).ok());
      Result<RouteMap> back = ReadRouteMap(path);
      INFO(back.status().ToString());
      REQUIRE(back.ok());
      RequireMapsEqual(map, *back);
      REQUIRE(back->FindChannel("gist/color")->quantization == q);
      REQUIRE(ValidateMapFile(path).ok());
      // A header-only read checks the shapes without loading the codes.
      ReadOptions headers;
      headers.load_descriptors = false;
      REQUIRE(ReadRouteMap(path, headers).ok());
    }
  }
}

TEST_CASE("bad quantisation parameters are errors naming the field", "[map_io][quantized]") {
  RandomMapOptions o;
  o.gist_storage = Quantization::kQ8;
  const RouteMap good = MakeRandomMap(911, o);
  REQUIRE(ValidateRouteMap(good).ok());
  const std::vector<Invalidation> cases = {
      {"quant_scale has", [](RouteMap& m) { m.FindChannel("gist/color")->quant_scale.pop_back(); }},
      {"quant_offset has",
       [](RouteMap& m) { m.FindChannel("gist/color")->quant_offset.push_back(0.0f); }},
      {"quant_scale[2] = nan must be finite",
       [](RouteMap& m) { m.FindChannel("gist/color")->quant_scale[2] = NAN; }},
      {"quant_scale[1] = -0.5 must be finite and >= 0",
       [](RouteMap& m) { m.FindChannel("gist/color")->quant_scale[1] = -0.5f; }},
      {"quant_offset[0] = inf",
       [](RouteMap& m) { m.FindChannel("gist/color")->quant_offset[0] = INFINITY; }},
      {"code bytes", [](RouteMap& m) { m.FindChannel("gist/color")->u8.pop_back(); }},
      {"needs element type uint8 (quantised codes)",
       [](RouteMap& m) { m.FindChannel("gist/color")->element_type = ElementType::kFloat32; }},
      {"needs metric l2",
       [](RouteMap& m) {
         Channel* c = m.FindChannel("ldb/infrared");
         c->quantization = Quantization::kQ8;
         c->quant_offset.assign(c->dimension, 0.0f);
         c->quant_scale.assign(c->dimension, 1.0f);
       }},
      {"not quantised",
       [](RouteMap& m) { m.FindChannel("ldb/infrared")->quant_scale.assign(32, 1.0f); }},
      {"a bow channel cannot be quantised",
       [](RouteMap& m) { m.FindChannel("bow/color")->quantization = Quantization::kQ4; }},
  };
  RequireEachRefused(good, cases, "channels[");
  SECTION("a q4 row with a non-zero unused nibble") {
    RandomMapOptions o4;
    o4.gist_storage = Quantization::kQ4;
    RouteMap m;
    for (uint32_t seed = 1;; ++seed) {  // A map whose gist dimension is odd.
      m = MakeRandomMap(920 + seed, o4);
      if (m.FindChannel("gist/color")->dimension % 2 == 1) break;
    }
    Channel* c = m.FindChannel("gist/color");
    c->u8[(c->dimension + 1) / 2 - 1] |= 0x10;
    const Status st = ValidateRouteMap(m);
    REQUIRE(Contains(st.message(), "unused code nibble"));
  }
}

TEST_CASE("reader: damaged quantisation objects name the HDF5 object", "[map_io][quantized]") {
  TempDir dir;
  RandomMapOptions o;
  o.gist_storage = Quantization::kQ8;
  const RouteMap map = MakeRandomMap(931, o);
  const std::string path = dir.File("q.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  SECTION("a NaN scale reads, fails validation naming quant_scale") {
    SetElement<float>(path, "/channels/gist/color/quant_scale", 1, NAN, H5T_NATIVE_FLOAT);
    const Status st = ValidateMapFile(path);
    REQUIRE(st.code() == StatusCode::kCorrupt);
    REQUIRE(Contains(st.message(), "quant_scale[1]"));
  }
  SECTION("a quant_scale of the wrong size") {
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    REQUIRE(f >= 0);
    REQUIRE(H5Ldelete(f, "/channels/gist/color/quant_scale", H5P_DEFAULT) >= 0);
    const hsize_t three = 3;
    const hid_t space = H5Screate_simple(1, &three, nullptr);
    const hid_t d = H5Dcreate2(f, "/channels/gist/color/quant_scale", H5T_IEEE_F32LE, space,
                               H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    REQUIRE(d >= 0);
    const float v[3] = {1, 1, 1};
    REQUIRE(H5Dwrite(d, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, v) >= 0);
    H5Dclose(d);
    H5Sclose(space);
    H5Fclose(f);
    RequireReadCorrupt(path, {"/channels/gist/color/quant_scale"});
  }
  SECTION("an unknown quantization name") {
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    REQUIRE(f >= 0);
    const hid_t g = H5Gopen2(f, "/channels/gist/color", H5P_DEFAULT);
    REQUIRE(H5Adelete(g, "quantization") >= 0);
    const hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, 2);
    const hid_t s = H5Screate(H5S_SCALAR);
    const hid_t a = H5Acreate2(g, "quantization", t, s, H5P_DEFAULT, H5P_DEFAULT);
    REQUIRE(H5Awrite(a, t, "q7") >= 0);
    H5Aclose(a);
    H5Sclose(s);
    H5Tclose(t);
    H5Gclose(g);
    H5Fclose(f);
    RequireReadCorrupt(path, {"quantization 'q7'"});
  }
}
