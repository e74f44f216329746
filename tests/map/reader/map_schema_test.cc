// The writer's output against the machine-readable schema (schemas/route_map_v1.schema.json),
// in both directions, walking the file with the raw HDF5 API (not the library's own layer);
// and the file read by stock tools (h5dump, h5py).
#include <hdf5.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "common/test_support.h"
#include "map/reader/map_test_util.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"

using namespace mpr::map;
using mpr::test::TempDir;

namespace {

struct Attr {
  std::string dtype;
  int64_t npoints = 0;
  nlohmann::json value;  // scalar ints and strings
};

struct Object {
  std::string kind;  // "group" / "dataset"
  std::string dtype;
  std::vector<uint64_t> dims;
  bool chunked = false, shuffle = false, deflate = false, fletcher32 = false;
  std::map<std::string, Attr> attrs;
};

std::string TypeName(hid_t t) {
  const H5T_class_t cls = H5Tget_class(t);
  const size_t size = H5Tget_size(t);
  if (cls == H5T_FLOAT) return size == 8 ? "float64" : size == 4 ? "float32" : "float?";
  if (cls == H5T_INTEGER) {
    const bool s = H5Tget_sign(t) == H5T_SGN_2;
    return std::string(s ? "int" : "uint") + std::to_string(8 * size);
  }
  if (cls == H5T_STRING) {
    // Fixed-length UTF-8 (the writer never uses variable-length strings, see h5.cc).
    return H5Tis_variable_str(t) <= 0 && H5Tget_cset(t) == H5T_CSET_UTF8 ? "string" : "string?";
  }
  return "other";
}

std::vector<uint64_t> Dims(hid_t space) {
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> d(rank > 0 ? rank : 0);
  if (rank > 0) H5Sget_simple_extent_dims(space, d.data(), nullptr);
  return std::vector<uint64_t>(d.begin(), d.end());
}

herr_t AttrCallback(hid_t loc, const char* name, const H5A_info_t*, void* data) {
  auto* attrs = static_cast<std::map<std::string, Attr>*>(data);
  const hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
  const hid_t t = H5Aget_type(a);
  const hid_t s = H5Aget_space(a);
  Attr attr;
  attr.dtype = TypeName(t);
  attr.npoints = H5Sget_simple_extent_npoints(s);
  if (attr.npoints == 1 && H5Tget_class(t) == H5T_INTEGER) {
    int64_t v = 0;
    H5Aread(a, H5T_NATIVE_INT64, &v);
    attr.value = v;
  } else if (attr.npoints == 1 && attr.dtype == "string") {
    std::vector<char> buf(H5Tget_size(t) + 1, '\0');
    H5Aread(a, t, buf.data());
    attr.value = std::string(buf.data());
  }
  H5Sclose(s);
  H5Tclose(t);
  H5Aclose(a);
  (*attrs)[name] = attr;
  return 0;
}

herr_t VisitCallback(hid_t root, const char* name, const H5O_info_t* info, void* data) {
  auto* objects = static_cast<std::map<std::string, Object>*>(data);
  const std::string path = std::string(name) == "." ? "/" : "/" + std::string(name);
  Object o;
  const hid_t obj = H5Oopen(root, name, H5P_DEFAULT);
  if (info->type == H5O_TYPE_GROUP) {
    o.kind = "group";
  } else if (info->type == H5O_TYPE_DATASET) {
    o.kind = "dataset";
    const hid_t t = H5Dget_type(obj);
    const hid_t s = H5Dget_space(obj);
    const hid_t p = H5Dget_create_plist(obj);
    o.dtype = TypeName(t);
    o.dims = Dims(s);
    o.chunked = H5Pget_layout(p) == H5D_CHUNKED;
    for (int i = 0; i < H5Pget_nfilters(p); ++i) {
      unsigned flags = 0, cfg = 0;
      size_t n = 0;
      const H5Z_filter_t f = H5Pget_filter2(p, i, &flags, &n, nullptr, 0, nullptr, &cfg);
      o.shuffle |= f == H5Z_FILTER_SHUFFLE;
      o.deflate |= f == H5Z_FILTER_DEFLATE;
      o.fletcher32 |= f == H5Z_FILTER_FLETCHER32;
    }
    H5Pclose(p);
    H5Sclose(s);
    H5Tclose(t);
  } else {
    o.kind = "other";
  }
  H5Aiterate2(obj, H5_INDEX_NAME, H5_ITER_INC, nullptr, AttrCallback, &o.attrs);
  H5Oclose(obj);
  (*objects)[path] = o;
  return 0;
}

std::map<std::string, Object> WalkFile(const std::string& path) {
  std::map<std::string, Object> objects;
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  REQUIRE(f >= 0);
  REQUIRE(H5Ovisit(f, H5_INDEX_NAME, H5_ITER_INC, VisitCallback, &objects) >= 0);
  H5Fclose(f);
  return objects;
}

std::vector<std::string> Split(const std::string& path) {
  std::vector<std::string> parts;
  std::stringstream ss(path);
  std::string p;
  while (std::getline(ss, p, '/')) {
    if (!p.empty()) parts.push_back(p);
  }
  return parts;
}

bool Matches(const std::string& pattern, const std::string& path) {
  const auto a = Split(pattern);
  const auto b = Split(path);
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].front() == '{' && a[i].back() == '}') continue;
    if (a[i] != b[i]) return false;
  }
  return true;
}

std::string Parent(const std::string& path) {
  const size_t slash = path.rfind('/');
  return slash == 0 ? "/" : path.substr(0, slash);
}

std::string Base(const std::string& path) { return path.substr(path.rfind('/') + 1); }

// Resolves a shape symbol for the dataset at `path`.
int64_t Resolve(const std::string& sym, const std::string& path,
                const std::map<std::string, Object>& objects, const std::string& file) {
  const size_t plus = sym.find('+');
  if (plus != std::string::npos) {
    return Resolve(sym.substr(0, plus), path, objects, file) + std::stoll(sym.substr(plus + 1));
  }
  const std::string parent = Parent(path);
  auto attr = [&](const std::string& obj, const std::string& name) -> int64_t {
    REQUIRE(objects.count(obj));
    REQUIRE(objects.at(obj).attrs.count(name));
    return objects.at(obj).attrs.at(name).value.get<int64_t>();
  };
  auto len = [&](const std::string& obj) -> int64_t {
    REQUIRE(objects.count(obj));
    return static_cast<int64_t>(objects.at(obj).dims.at(0));
  };
  if (sym == "frames") return attr("/frames", "count");
  if (sym == "segments") return attr("/segments", "count");
  if (sym == "dimension") return attr(parent, "dimension");
  if (sym == "row_length") {
    // Elements of one stored row: q4 codes pack two dimensions per byte.
    const auto& attrs = objects.at(parent).attrs;
    const bool q4 =
        attrs.count("quantization") && attrs.at("quantization").value.get<std::string>() == "q4";
    const int64_t dim = attr(parent, "dimension");
    return q4 ? (dim + 1) / 2 : dim;
  }
  if (sym == "entries") return len(parent + "/word");
  if (sym == "nodes") return attr("/vocabulary", "node_count");
  if (sym == "words") return attr("/vocabulary", "word_count");
  if (sym == "descriptor_bytes") return attr("/vocabulary", "descriptor_bytes");
  if (sym == "cells") return len("/grid/cell_x");
  if (sym == "inputs") return len(parent + "/input_role");
  if (sym == "skipped") return -1;
  if (sym == "pseudo_queries") return len("/calibration/frame");
  if (sym == "links") return -1;  // offsets[frames]: checked by the reader, not here.
  if (sym == "size_bytes") return attr(parent, "size_bytes");
  if (sym == "fixes") {
    Result<RouteMap> m = ReadRouteMap(file);
    REQUIRE(m.ok());
    int64_t n = 0;
    for (const MapFrame& f : m->frames) n += f.gnss_valid();
    return n;
  }
  FAIL("unknown shape symbol " << sym);
  return 0;
}

bool WhenHolds(const nlohmann::json& entry, const std::string& parent,
               const std::map<std::string, Object>& objects) {
  if (!entry.contains("when")) return true;
  const nlohmann::json& w = entry["when"];
  const auto& attrs = objects.at(parent).attrs;
  const std::string value =
      attrs.count(w["attribute"]) ? attrs.at(w["attribute"]).value.get<std::string>() : "";
  if (w.contains("equals")) return value == w["equals"].get<std::string>();
  return value != w["not_equals"].get<std::string>();
}

// Checks the file against the schema in both directions.
void CheckAgainstSchema(const std::string& file, const nlohmann::json& schema) {
  const std::map<std::string, Object> objects = WalkFile(file);
  const nlohmann::json& entries = schema["objects"];
  // File -> schema: every object and attribute is declared and has the declared form.
  for (const auto& [path, o] : objects) {
    INFO("file object " << path);
    const nlohmann::json* entry = nullptr;
    for (const nlohmann::json& e : entries) {
      if (Matches(e["path"], path)) entry = &e;
    }
    if (entry == nullptr) FAIL("undeclared object " << path);
    REQUIRE(o.kind == (*entry)["kind"].get<std::string>());
    std::set<std::string> declared;
    const nlohmann::json declared_attrs = entry->value("attributes", nlohmann::json::array());
    for (const nlohmann::json& a : declared_attrs) {
      declared.insert(a["name"].get<std::string>());
    }
    for (const auto& [name, attr] : o.attrs) {
      INFO("attribute " << name);
      REQUIRE(declared.count(name) == 1);
    }
    if (o.kind == "group") {
      for (const nlohmann::json& a : declared_attrs) {
        const std::string name = a["name"];
        INFO("attribute " << name);
        if (a["required"].get<bool>()) REQUIRE(o.attrs.count(name) == 1);
        if (!o.attrs.count(name)) continue;
        const Attr& attr = o.attrs.at(name);
        REQUIRE(attr.dtype == a["dtype"].get<std::string>());
        REQUIRE(attr.npoints == 1);
        if (a.contains("value")) REQUIRE(attr.value == a["value"]);
      }
    } else {
      const std::string dtype = (*entry)["dtype"];
      if (dtype == "float32|uint8") {
        const std::string element =
            objects.at(Parent(path)).attrs.at("element_type").value.get<std::string>();
        REQUIRE(o.dtype == element);
      } else {
        REQUIRE(o.dtype == dtype);
      }
      const nlohmann::json& shape = (*entry)["shape"];
      REQUIRE(o.dims.size() == shape.size());
      for (size_t i = 0; i < shape.size(); ++i) {
        const int64_t want = Resolve(shape[i], path, objects, file);
        if (want >= 0) REQUIRE(static_cast<int64_t>(o.dims[i]) == want);
      }
      if ((*entry)["storage"] == "compressed") {
        REQUIRE(o.chunked);
        REQUIRE(o.shuffle);
        REQUIRE(o.deflate);
        REQUIRE(o.fletcher32);
      } else {
        REQUIRE_FALSE(o.chunked);
      }
      REQUIRE(WhenHolds(*entry, Parent(path), objects));
    }
  }
  // Schema -> file: every required object exists under every instance of its parent.
  for (const nlohmann::json& e : entries) {
    const std::string pattern = e["path"];
    if (pattern == "/") {
      REQUIRE(objects.count("/"));
      continue;
    }
    const std::string parent_pattern = Parent(pattern);
    for (const auto& [path, o] : objects) {
      if (!Matches(parent_pattern, path)) continue;
      const std::string child = path == "/" ? "/" + Base(pattern) : path + "/" + Base(pattern);
      const bool placeholder = Base(pattern).front() == '{';
      if (placeholder) continue;  // repeated children: checked from the file side
      INFO("schema object " << pattern << " under " << path);
      const bool required = e["required"].get<bool>() && WhenHolds(e, path, objects);
      if (required) REQUIRE(objects.count(child) == 1);
      if (!WhenHolds(e, path, objects)) REQUIRE(objects.count(child) == 0);
    }
  }
}

nlohmann::json LoadSchema() {
  Result<std::string> text =
      ReadFileToString(mpr::test::SourcePath("schemas/route_map_v1.schema.json"));
  REQUIRE(text.ok());
  return nlohmann::json::parse(*text);
}

bool HaveProgram(const std::string& path) {
  if (std::system(("test -x " + path).c_str()) == 0) return true;
  if (mpr::test::InCi()) FAIL(path << " is missing (install hdf5-tools / python3-h5py)");
  WARN(path << " is missing: skipped");
  return false;
}

std::string RunCommand(const std::string& cmd, int* status) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  REQUIRE(p != nullptr);
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  *status = pclose(p);
  return out;
}

}  // namespace

TEST_CASE("writer output matches the machine-readable schema in both directions", "[schema]") {
  const nlohmann::json schema = LoadSchema();
  REQUIRE(schema["format"] == "mpr-route-map");
  REQUIRE(schema["schema_version"]["major"] == kSchemaVersionMajor);
  REQUIRE(schema["schema_version"]["minor"] == kSchemaVersionMinor);
  TempDir dir;
  std::vector<mpr::test::RandomMapOptions> variants(8);
  variants[5].networks = 2;
  variants[6].gist_storage = Quantization::kQ8;  // Quantised channels (schema 1.2).
  variants[7].gist_storage = Quantization::kQ4;
  variants[1].fix_fraction = 0;
  variants[2].bow = false;
  variants[2].provenance = false;
  variants[3].segments = 0;
  variants[4].dense_f32 = variants[4].dense_u8 = variants[4].bow = false;
  variants[0].calibration = variants[1].calibration = true;  // The optional /calibration group.
  variants[0].ann = variants[2].ann = true;                  // The optional /ann group.
  for (size_t i = 0; i < variants.size(); ++i) {
    INFO("variant " << i);
    const RouteMap map = mpr::test::MakeRandomMap(300 + i, variants[i]);
    const std::string path = dir.File("m" + std::to_string(i) + ".h5");
    REQUIRE(WriteRouteMap(map, path).ok());
    CheckAgainstSchema(path, schema);
  }
}

TEST_CASE("schema entries are complete", "[schema]") {
  const nlohmann::json schema = LoadSchema();
  for (const nlohmann::json& e : schema["objects"]) {
    INFO(e.dump());
    REQUIRE(e.contains("path"));
    REQUIRE((e["kind"] == "group" || e["kind"] == "dataset"));
    REQUIRE(e["required"].is_boolean());
    REQUIRE(e["description"].is_string());
    if (e["kind"] == "dataset") {
      REQUIRE(e["dtype"].is_string());
      REQUIRE(e["shape"].is_array());
      REQUIRE(e.contains("unit"));
      REQUIRE((e["storage"] == "compressed" || e["storage"] == "contiguous"));
    } else {
      for (const nlohmann::json& a : e["attributes"]) {
        REQUIRE(a["dtype"].is_string());
        REQUIRE(a["required"].is_boolean());
        REQUIRE(a.contains("unit"));
      }
    }
  }
}

TEST_CASE("stock tools read a written map", "[schema]") {
  TempDir dir;
  const RouteMap map = mpr::test::MakeRandomMap(401);
  const std::string path = dir.File("m.h5");
  REQUIRE(WriteRouteMap(map, path).ok());
  if (HaveProgram("/usr/bin/h5dump")) {
    int status = 0;
    const std::string out = RunCommand("/usr/bin/h5dump -H '" + path + "' 2>&1", &status);
    INFO(out);
    REQUIRE(status == 0);
    REQUIRE(out.find("GROUP \"frames\"") != std::string::npos);
    REQUIRE(out.find("DATASET \"lat_deg\"") != std::string::npos);
    REQUIRE(out.find("ATTRIBUTE \"schema_version_major\"") != std::string::npos);
    REQUIRE(out.find("GROUP \"gist\"") != std::string::npos);
    const std::string format =
        RunCommand("/usr/bin/h5dump -a /format '" + path + "' 2>&1", &status);
    INFO(format);
    REQUIRE(status == 0);
    REQUIRE(format.find("\"mpr-route-map\"") != std::string::npos);
    // The checksummed payload passes h5dump's own read of every dataset.
    const std::string full = RunCommand("/usr/bin/h5dump '" + path + "' > /dev/null 2>&1", &status);
    REQUIRE(status == 0);
  }
  if (HaveProgram("/usr/bin/python3") &&
      std::system("/usr/bin/python3 -c 'import h5py' > /dev/null 2>&1") == 0) {
    const std::string script =
        "import h5py, json, sys\n"
        "f = h5py.File(sys.argv[1], 'r')\n"
        "s = lambda v: v.decode() if isinstance(v, bytes) else str(v)\n"
        "print(json.dumps({\n"
        " 'format': s(f.attrs['format']),\n"
        " 'major': int(f.attrs['schema_version_major']),\n"
        " 'frames': int(f['frames'].attrs['count']),\n"
        " 'first_id': f['frames/id'].asstr()[0],\n"
        " 'lat0': (lambda v: None if v != v else v)(float(f['frames/lat_deg'][0])),\n"
        " 'gist_shape': list(f['channels/gist/color/data'].shape),\n"
        " 'gist00': float(f['channels/gist/color/data'][0, 0]),\n"
        " 'nnz': int(f['channels/bow/color/indptr'][-1]),\n"
        " 'weights': json.loads(f['matcher'].attrs['weights']),\n"
        " 'fletcher32': bool(f['channels/gist/color/data'].fletcher32),\n"
        " 'compression': f['channels/gist/color/data'].compression}))\n";
    REQUIRE(WriteFileAtomically(dir.File("check.py"), script).ok());
    int status = 0;
    const std::string out =
        RunCommand("/usr/bin/python3 '" + dir.File("check.py") + "' '" + path + "'", &status);
    INFO(out);
    REQUIRE(status == 0);
    const nlohmann::json j = nlohmann::json::parse(out);
    REQUIRE(j["format"] == "mpr-route-map");
    REQUIRE(j["major"] == kSchemaVersionMajor);
    REQUIRE(j["frames"] == map.frames.size());
    REQUIRE(j["first_id"] == map.frames[0].id);
    const Channel* gist = map.FindChannel("gist/color");
    REQUIRE(j["gist_shape"] ==
            std::vector<int64_t>{static_cast<int64_t>(map.frames.size()), gist->dimension});
    REQUIRE(j["gist00"].get<double>() == static_cast<double>(gist->f32[0]));
    REQUIRE(j["nnz"] == map.FindChannel("bow/color")->bow_word.size());
    REQUIRE(j["weights"].size() == map.matcher.weights.size());
    REQUIRE(j["fletcher32"] == true);
    REQUIRE(j["compression"] == "gzip");
    if (map.frames[0].gnss_valid()) REQUIRE(j["lat0"].get<double>() == map.frames[0].fix.lat_deg);
  } else {
    WARN("/usr/bin/python3 with h5py is missing: h5py check skipped");
    if (mpr::test::InCi()) FAIL("h5py missing in CI");
  }
}
