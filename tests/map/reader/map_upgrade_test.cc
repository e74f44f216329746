// Upgrading the pre-release v0 layout (map_upgrade.cc) to v1 while reading. The v0 file is
// written here with the raw HDF5 C API, independently of the library's writer.
#include <hdf5.h>

#include <catch2/catch.hpp>
#include <cmath>

#include "common/test_support.h"
#include "map/reader/map_test_util.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/ops/map_info.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

using namespace mpr::map;
using mpr::test::TempDir;

namespace {

// A scalar attribute stored as `file_type`, written from `v` of memory type `mem_type`.
template <typename T>
void ScalarAttr(hid_t loc, const char* name, hid_t file_type, hid_t mem_type, T v) {
  const hid_t s = H5Screate(H5S_SCALAR);
  const hid_t a = H5Acreate2(loc, name, file_type, s, H5P_DEFAULT, H5P_DEFAULT);
  REQUIRE(H5Awrite(a, mem_type, &v) >= 0);
  H5Aclose(a);
  H5Sclose(s);
}

void IntAttr(hid_t loc, const char* name, int32_t v) {
  ScalarAttr(loc, name, H5T_STD_I32LE, H5T_NATIVE_INT32, v);
}

void Int64Attr(hid_t loc, const char* name, int64_t v) {
  ScalarAttr(loc, name, H5T_STD_I64LE, H5T_NATIVE_INT64, v);
}

// Fixed-length strings on purpose: old writers used them; the reader handles both.
void StrAttr(hid_t loc, const char* name, const std::string& v) {
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, v.size() + 1);
  const hid_t s = H5Screate(H5S_SCALAR);
  const hid_t a = H5Acreate2(loc, name, t, s, H5P_DEFAULT, H5P_DEFAULT);
  REQUIRE(H5Awrite(a, t, v.c_str()) >= 0);
  H5Aclose(a);
  H5Sclose(s);
  H5Tclose(t);
}

void Strings(hid_t loc, const char* name, const std::vector<std::string>& v) {
  size_t width = 1;
  for (const std::string& s : v) width = std::max(width, s.size() + 1);
  std::vector<char> buf(width * v.size(), '\0');
  for (size_t i = 0; i < v.size(); ++i)
    std::copy(v[i].begin(), v[i].end(), buf.begin() + i * width);
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, width);
  const hsize_t n = v.size();
  const hid_t s = H5Screate_simple(1, &n, nullptr);
  const hid_t d = H5Dcreate2(loc, name, t, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  REQUIRE(d >= 0);
  REQUIRE(H5Dwrite(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) >= 0);
  H5Dclose(d);
  H5Sclose(s);
  H5Tclose(t);
}

template <typename T>
void Array(hid_t loc, const char* name, hid_t file_type, hid_t mem_type, std::vector<hsize_t> dims,
           const std::vector<T>& data) {
  const hid_t s = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t d = H5Dcreate2(loc, name, file_type, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  REQUIRE(d >= 0);
  REQUIRE(H5Dwrite(d, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) >= 0);
  H5Dclose(d);
  H5Sclose(s);
}

struct V0Frame {
  std::string name;
  double time_ms;
  double lat, lon;  // 0, 0 = no fix
};

// Writes a v0 map (layout documented in map_upgrade.cc and route_map_v1.md).
void WriteV0(const std::string& path, const std::vector<V0Frame>& frames, int signed_zone,
             int gist_dim, const std::vector<float>& gist) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  REQUIRE(f >= 0);
  StrAttr(f, "format", "mpr-route-map");
  IntAttr(f, "schema_version_major", 0);
  IntAttr(f, "schema_version_minor", 0);
  IntAttr(f, "image_width", 320);
  IntAttr(f, "image_height", 240);
  IntAttr(f, "utm_zone", signed_zone);
  const hid_t g = H5Gcreate2(f, "frames", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  std::vector<std::string> names, images;
  std::vector<double> time, position, utm;
  for (const V0Frame& fr : frames) {
    names.push_back(fr.name);
    images.push_back(fr.name + ".png");
    time.push_back(fr.time_ms);
    position.push_back(fr.lat);
    position.push_back(fr.lon);
    if (fr.lat == 0 && fr.lon == 0) {
      utm.push_back(0);
      utm.push_back(0);
    } else {
      Result<UtmPoint> p = ToUtm(fr.lat, fr.lon, std::abs(signed_zone), signed_zone > 0);
      REQUIRE(p.ok());
      utm.push_back(p->easting_m);
      utm.push_back(p->northing_m);
    }
  }
  const hsize_t n = frames.size();
  Strings(g, "name", names);
  Strings(g, "image", images);
  Array(g, "time_ms", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, time);
  Array(g, "position", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 2}, position);
  Array(g, "utm", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 2}, utm);
  H5Gclose(g);
  const hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  const hid_t c = H5Gcreate2(f, "channels/gist/color", lcpl, H5P_DEFAULT, H5P_DEFAULT);
  H5Pclose(lcpl);
  StrAttr(c, "name", "gist/color");
  StrAttr(c, "kind", "gist");
  StrAttr(c, "modality", "color");
  StrAttr(c, "metric", "l2");
  StrAttr(c, "element_type", "float32");
  Int64Attr(c, "dimension", gist_dim);
  StrAttr(c, "params", "{\"orientations\":8}");
  Array(c, "data", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {n, static_cast<hsize_t>(gist_dim)}, gist);
  H5Gclose(c);
  H5Fclose(f);
}

}  // namespace

TEST_CASE("a v0 file is upgraded to a correct v1 map while reading", "[upgrade]") {
  TempDir dir;
  const std::string path = dir.File("old.h5");
  std::vector<V0Frame> frames;
  GnssFix pos{-33.87, 151.21};
  for (int i = 0; i < 30; ++i) {
    pos = OffsetByMetres(pos, 3.0, 1.0);
    const bool fix = i % 6 != 2;
    frames.push_back({"f" + std::to_string(i), 1000.0 * i + 250.0, fix ? pos.lat_deg : 0.0,
                      fix ? pos.lon_deg : 0.0});
  }
  const int dim = 16;
  std::vector<float> gist(frames.size() * dim);
  for (size_t k = 0; k < gist.size(); ++k) gist[k] = 0.01f * static_cast<float>(k);
  WriteV0(path, frames, -56, dim, gist);

  Result<std::pair<int, int>> version = ReadMapSchemaVersion(path);
  REQUIRE(version.ok());
  REQUIRE(version->first == 0);

  Result<RouteMap> map = ReadRouteMap(path);
  INFO(map.status().ToString());
  REQUIRE(map.ok());
  REQUIRE(map->schema_major == kSchemaVersionMajor);
  REQUIRE(map->image_width == 320);
  REQUIRE(map->image_height == 240);
  REQUIRE(map->utm_zone == 56);
  REQUIRE_FALSE(map->utm_north);
  REQUIRE(map->frames.size() == frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    const MapFrame& f = map->frames[i];
    REQUIRE(f.id == frames[i].name);
    REQUIRE(f.color_source == frames[i].name + ".png");
    REQUIRE(f.timestamp_s == Approx(frames[i].time_ms / 1000.0));
    REQUIRE(f.segment == 0);
    if (i % 6 == 2) {
      REQUIRE_FALSE(f.gnss_valid());
      REQUIRE(std::isnan(f.easting_m));
    } else {
      REQUIRE(f.fix.lat_deg == frames[i].lat);
      REQUIRE(std::isfinite(f.northing_m));
      REQUIRE(std::isnan(f.fix.alt_m));
    }
  }
  REQUIRE(map->segments.size() == 1);
  REQUIRE(map->segments[0].frame_count == static_cast<int64_t>(frames.size()));
  REQUIRE(map->channels.size() == 1);
  REQUIRE(map->channels[0].f32 == gist);
  REQUIRE(map->channels[0].params["orientations"] == 8);
  REQUIRE(map->matcher.weights.at("gist/color") == 1.0);
  REQUIRE(map->provenance.size() == 1);
  REQUIRE(map->provenance[0].tool == "map_upgrade");
  // The grid index was built during the upgrade and is consistent; the whole map validates.
  REQUIRE(map->grid.frame_index.size() == frames.size() - 5);
  const Status valid = ValidateRouteMap(*map);
  INFO(valid.ToString());
  REQUIRE(valid.ok());
  REQUIRE(ValidateMapFile(path).ok());

  // The file on disk is untouched (the upgrade ran on an in-memory copy).
  REQUIRE(ReadMapSchemaVersion(path)->first == 0);
  Result<MapSummary> summary = SummarizeMapFile(path);
  REQUIRE(summary.ok());
  REQUIRE(summary->schema_major == 0);

  // Writing the upgraded map produces a v1 file that reads back identically.
  REQUIRE(WriteRouteMap(*map, dir.File("new.h5")).ok());
  Result<RouteMap> again = ReadRouteMap(dir.File("new.h5"));
  REQUIRE(again.ok());
  mpr::test::RequireMapsEqual(*map, *again);
}

TEST_CASE("an old version without an upgrade path is refused", "[upgrade]") {
  TempDir dir;
  const std::string path = dir.File("old.h5");
  WriteV0(path, {{"a", 0, 0, 0}}, 0, 4, std::vector<float>(4, 1.0f));
  {
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    const hid_t a = H5Aopen(f, "schema_version_minor", H5P_DEFAULT);
    const int32_t v = 3;
    H5Awrite(a, H5T_NATIVE_INT32, &v);
    H5Aclose(a);
    H5Fclose(f);
  }
  Result<RouteMap> r = ReadRouteMap(path);
  REQUIRE(r.status().code() == StatusCode::kUnsupportedVersion);
  REQUIRE(r.status().message().find("0.3") != std::string::npos);
  REQUIRE(r.status().message().find(path) != std::string::npos);
}
