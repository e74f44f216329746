// The `mpr` Python module (pybind11): read a route map into numpy arrays and run the online
// matcher from Python. The contract, as Python users see it, is in the module and function
// docstrings below and in README.md ("Python").
//
// Why it looks like this:
// - Errors: every library Status that is not OK becomes `mpr.Error` (a RuntimeError) whose
//   message is the library's message unchanged and whose `code` attribute is the StatusCode
//   name ("not found", "corrupt", ...). Wrong Python types are TypeError / ValueError.
// - The GIL is released while a map is read, while an image file is decoded and while a frame
//   is matched (pure C++), so other Python threads run meanwhile; it is taken back outside any
//   destructor (WithoutGil), so a daemon thread ended at interpreter exit does not abort the
//   process. A Matcher is not thread-safe (it holds the walk): each PyMatcher serialises its
//   own calls with a mutex. No thread waits for the GIL while holding that mutex, so taking it
//   either way round cannot deadlock (pushes take it without the GIL, close() with it).
// - Results are the per-query output of mapmatch (MatchResultToJson) turned into a dict, so the
//   Python fields are exactly the JSON-line fields, NaN as None.
// - Every attribute and method reaches its C++ object through Self<T>, which raises TypeError
//   for an object made by cls.__new__(cls) alone (copy.copy, pickle, a careless subclass):
//   pybind11 2.10 would run the method on storage no constructor ever touched.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <type_traits>
#include <vector>

#include <opencv2/core.hpp>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/sign/map_signature.h"
#include "mpr/match/descriptors/descriptor.h"
#include "mpr/match/descriptors/preprocess.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace py = pybind11;

namespace {

using mpr::map::Status;

// Text from the library or the file (a message naming a path, a frame id, a source path) as
// a str, bytes that are not UTF-8 kept as surrogates (os.fsdecode's "surrogateescape"; os.fsencode
// gives the bytes back): a Latin-1 file name in a message or a map never raises
// UnicodeDecodeError instead of the answer or the mpr.Error.
py::str FsStr(const std::string& s) {
  PyObject* o =
      PyUnicode_DecodeUTF8(s.data(), static_cast<Py_ssize_t>(s.size()), "surrogateescape");
  if (!o) throw py::error_already_set();
  return py::reinterpret_steal<py::str>(o);
}

// Whether `dt` is the element type T in native byte order. Compared by type number, not by
// identity: a dtype that came through pickle (a frame from a multiprocessing.Queue) or carries
// metadata is an equal but separate object.
template <typename T>
bool IsDtype(const py::dtype& dt) {
  const py::dtype want = py::dtype::of<T>();
  if (dt.num() != want.num() || dt.itemsize() != want.itemsize() || dt.has_fields()) return false;
  const char order = dt.byteorder();  // '=' native, '|' not applicable, '<' / '>' explicit
  const uint16_t probe = 1;
  const bool little = *reinterpret_cast<const uint8_t*>(&probe) == 1;
  return order == '=' || order == '|' || (order == '<' && little) || (order == '>' && !little);
}

py::object& ErrorType() {
  static py::object* type = nullptr;  // Set once at import; lives as long as the module.
  if (!type) type = new py::object();
  return *type;
}

[[noreturn]] void Raise(const Status& s) {
  py::object error = ErrorType()(FsStr(s.message()));
  error.attr("code") = mpr::map::StatusCodeName(s.code());
  PyErr_SetObject(ErrorType().ptr(), error.ptr());
  throw py::error_already_set();
}

template <typename T>
T Unwrap(mpr::map::Result<T> r) {
  if (!r.ok()) Raise(r.status());
  return std::move(r).value();
}

// Runs f with the GIL released and takes it back outside any destructor: at interpreter exit
// Python ends a daemon thread that asks for the GIL back (pthread_exit, a forced unwind), and a
// forced unwind out of a destructor (py::gil_scoped_release's) aborts the process. f must not
// touch Python objects.
template <typename F>
auto WithoutGil(F&& f) -> decltype(f()) {
  using R = decltype(f());
  PyThreadState* state = PyEval_SaveThread();
  std::exception_ptr error;
  std::conditional_t<std::is_void_v<R>, int, R> result{};
  try {
    if constexpr (std::is_void_v<R>) {
      f();
    } else {
      result = f();
    }
  } catch (...) {
    error = std::current_exception();
  }
  PyEval_RestoreThread(state);
  if (error) std::rethrow_exception(error);
  if constexpr (!std::is_void_v<R>) return result;
}

std::string TypeName(const py::handle& h) {
  return py::str(py::type::handle_of(h).attr("__name__")).cast<std::string>();
}

// h as T, or TypeError naming `what` and what it takes (pybind11's own cast error is a bare
// RuntimeError naming nothing).
template <typename T>
T Cast(const py::handle& h, const std::string& what, const char* expected) {
  try {
    return h.cast<T>();
  } catch (const py::cast_error&) {
    throw py::type_error(what + ": expected " + expected + ", got " + TypeName(h));
  }
}

// A file path argument: str, bytes or os.PathLike, as the file system's bytes (os.fsencode:
// names that are not UTF-8 survive); a NUL byte would silently cut the path short.
std::string PathArg(const py::handle& h, const std::string& what) {
  if (!(py::isinstance<py::str>(h) || py::isinstance<py::bytes>(h) ||
        py::isinstance(h, py::module_::import("os").attr("PathLike")))) {
    throw py::type_error(what + ": expected a path (str, bytes or os.PathLike), got " +
                         TypeName(h));
  }
  const std::string p = py::module_::import("os").attr("fsencode")(h).cast<std::string>();
  if (p.find('\0') != std::string::npos) {
    throw py::value_error(what + ": the path holds a NUL byte");
  }
  if (p.empty()) throw py::value_error(what + ": empty path");
  return p;
}

// The C++ object behind `self`, an instance of the bound class T. An instance made by calling
// T.__new__(T) directly (copy and pickle machinery do that) has none: its __init__ never ran,
// and pybind11 2.10 would hand a method uninitialised storage (a crash), so that is a
// TypeError here.
template <typename T>
T& Self(py::handle self) {
  const py::detail::type_info* info = py::detail::get_type_info(typeid(T));
  if (info == nullptr || !PyObject_TypeCheck(self.ptr(), info->type)) {
    throw py::type_error("expected an mpr object of the bound type");
  }
  auto* inst = reinterpret_cast<py::detail::instance*>(self.ptr());
  const py::detail::value_and_holder vh = inst->get_value_and_holder(info);
  if (!vh.holder_constructed() || vh.value_ptr() == nullptr) {
    const std::string name = info->type->tp_name;
    throw py::type_error(name + " object holds nothing: it was made by calling " + name +
                         ".__new__ directly (objects come from mpr.read_map and mpr.Matcher)");
  }
  return *vh.value_ptr<T>();
}

// A method of T bound with its self checked first (Self<T>).
template <typename T, typename R, typename... A>
auto OnSelf(R (T::*method)(A...)) {
  return [method](py::handle self, A... a) -> R {
    return (Self<T>(self).*method)(std::forward<A>(a)...);
  };
}

// A read-only field of T, its self checked first (Self<T>); a copy for Python.
template <typename T, typename D>
auto FieldOf(D T::*field) {
  return [field](py::handle self) -> D { return Self<T>(self).*field; };
}

py::object JsonToPy(const nlohmann::json& j) {
  return py::module_::import("json").attr("loads")(mpr::map::JsonText(j));
}

// A 1-D numpy array holding a copy of `v`.
template <typename T>
py::array_t<T> Array1(const std::vector<T>& v) {
  py::array_t<T> a(static_cast<py::ssize_t>(v.size()));
  if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(T));
  return a;
}

template <typename T>
py::array_t<T> Array2(const std::vector<T>& v, int64_t rows, int64_t cols) {
  py::array_t<T> a({static_cast<py::ssize_t>(rows), static_cast<py::ssize_t>(cols)});
  if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(T));
  return a;
}

// Per-frame double field as a 1-D float64 array.
template <typename F>
py::array_t<double> FrameColumn(const mpr::map::RouteMap& m, F get) {
  std::vector<double> v;
  v.reserve(m.frames.size());
  for (const auto& f : m.frames) v.push_back(get(f));
  return Array1(v);
}

// A read map: every field is a Python object built once at read time (copies, no references
// into C++ memory).
struct PyMap {
  std::string path;
  int schema_major = 0, schema_minor = 0, image_width = 0, image_height = 0, utm_zone = 0;
  bool utm_north = true;
  py::list frame_ids;
  py::array_t<double> lat_deg, lon_deg, alt_m, accuracy_m, easting_m, northing_m, timestamp_s;
  py::array_t<int32_t> segment;
  py::list segments;
  py::dict channels, channel_info, matcher_params;
  py::list color_sources, provenance;
  py::object vocabulary_fingerprint;
  int64_t num_frames = 0;
};

PyMap ToPyMap(const mpr::map::RouteMap& m, const std::string& path) {
  PyMap p;
  p.path = path;
  p.schema_major = m.schema_major;
  p.schema_minor = m.schema_minor;
  p.image_width = m.image_width;
  p.image_height = m.image_height;
  p.utm_zone = m.utm_zone;
  p.utm_north = m.utm_north;
  p.num_frames = static_cast<int64_t>(m.frames.size());
  std::vector<int32_t> seg;
  for (const auto& f : m.frames) {
    p.frame_ids.append(FsStr(f.id));
    p.color_sources.append(FsStr(f.color_source));
    seg.push_back(f.segment);
  }
  p.segment = Array1(seg);
  p.lat_deg = FrameColumn(m, [](const mpr::map::MapFrame& f) { return f.fix.lat_deg; });
  p.lon_deg = FrameColumn(m, [](const mpr::map::MapFrame& f) { return f.fix.lon_deg; });
  p.alt_m = FrameColumn(m, [](const mpr::map::MapFrame& f) { return f.fix.alt_m; });
  p.accuracy_m = FrameColumn(m, [](const mpr::map::MapFrame& f) { return f.fix.accuracy_m; });
  p.easting_m = FrameColumn(m, [](const mpr::map::MapFrame& f) { return f.easting_m; });
  p.northing_m = FrameColumn(m, [](const mpr::map::MapFrame& f) { return f.northing_m; });
  p.timestamp_s = FrameColumn(m, [](const mpr::map::MapFrame& f) { return f.timestamp_s; });
  for (const auto& s : m.segments) {
    py::dict d;
    d["name"] = FsStr(s.name);
    d["first_frame"] = s.first_frame;
    d["frame_count"] = s.frame_count;
    d["source"] = FsStr(s.source);
    p.segments.append(d);
  }
  const int64_t n = p.num_frames;
  for (const auto& c : m.channels) {
    py::dict info;
    info["kind"] = c.kind;
    info["modality"] = c.modality;
    info["metric"] = c.metric;
    info["dimension"] = c.dimension;
    info["storage"] = mpr::map::StorageName(c);
    info["params"] = JsonToPy(c.params);
    p.channel_info[py::str(c.name)] = info;
    if (c.sparse()) {
      // CSR, the layout scipy.sparse.csr_matrix((data, indices, indptr), shape) takes.
      py::dict s;
      s["indptr"] = Array1(c.bow_indptr);
      s["indices"] = Array1(c.bow_word);
      s["data"] = Array1(c.bow_weight);
      s["shape"] = py::make_tuple(n, c.dimension);
      p.channels[py::str(c.name)] = s;
    } else if (c.quantized()) {
      // Quantised l2 rows are handed out decoded (offset + scale * code), as float32.
      std::vector<float> rows(static_cast<size_t>(n * c.dimension));
      for (int64_t j = 0; j < n; ++j) mpr::map::DecodeRow(c, j, rows.data() + j * c.dimension);
      p.channels[py::str(c.name)] = Array2(rows, n, c.dimension);
    } else if (c.element_type == mpr::map::ElementType::kFloat32) {
      p.channels[py::str(c.name)] = Array2(c.f32, n, c.dimension);
    } else {
      p.channels[py::str(c.name)] = Array2(c.u8, n, c.dimension);
    }
  }
  py::dict w;
  for (const auto& [k, v] : m.matcher.weights) w[py::str(k)] = v;
  p.matcher_params["weights"] = w;
  p.matcher_params["n_q"] = m.matcher.n_q;
  p.matcher_params["v_min"] = m.matcher.v_min;
  p.matcher_params["v_max"] = m.matcher.v_max;
  p.matcher_params["threshold"] = m.matcher.threshold;
  p.matcher_params["gnss_radius_m"] = m.matcher.gnss_radius_m;
  if (m.matcher.confidence_threshold) {
    p.matcher_params["confidence_threshold"] = *m.matcher.confidence_threshold;
  }
  if (m.matcher.decision_revision) {
    p.matcher_params["decision_revision"] = *m.matcher.decision_revision;
  }
  for (const auto& pr : m.provenance) {
    py::dict d;
    d["tool"] = pr.tool;
    d["tool_version"] = pr.tool_version;
    d["created_utc"] = pr.created_utc;
    d["config"] = JsonToPy(pr.config);
    py::list inputs;
    for (const auto& in : pr.inputs) {
      py::dict i;
      i["role"] = in.role;
      i["path"] = FsStr(in.path);
      i["sha256"] = in.sha256;
      inputs.append(i);
    }
    d["inputs"] = inputs;
    py::list skipped;
    for (const std::string& f : pr.skipped_frames) skipped.append(FsStr(f));
    d["skipped_frames"] = skipped;
    p.provenance.append(d);
  }
  p.vocabulary_fingerprint =
      m.vocabulary.fingerprint.empty() ? py::none() : py::object(py::str(m.vocabulary.fingerprint));
  return p;
}

// The items of a comma-separated list, spaces around each dropped, empty items left out.
std::vector<std::string> SplitCommaList(const std::string& s) {
  std::vector<std::string> out;
  size_t a = 0;
  while (a <= s.size()) {
    size_t b = s.find(',', a);
    if (b == std::string::npos) b = s.size();
    const size_t x = s.find_first_not_of(' ', a);
    if (x != std::string::npos && x < b) {
      const size_t y = s.find_last_not_of(' ', b - 1);
      out.push_back(s.substr(x, y - x + 1));
    }
    a = b + 1;
  }
  return out;
}

// A list of names: a list of str, or one comma-separated str (spaces around each item
// dropped). Empty is refused: "no channels" or "no keys" is never meant as "all" or "none".
std::vector<std::string> ChannelList(const py::handle& h, const char* what) {
  std::vector<std::string> out;
  if (py::isinstance<py::str>(h)) {
    out = SplitCommaList(h.cast<std::string>());
  } else {
    out = Cast<std::vector<std::string>>(h, what,
                                         "a list of channel names or a comma-separated string");
  }
  if (out.empty()) {
    throw py::value_error(std::string(what) + ": empty (None for every channel)");
  }
  return out;
}

// PEM public key files: a path, a list of paths, or one comma-separated str. An empty set is
// refused: it would open unsigned and tampered maps, the opposite of what was asked for.
std::vector<std::string> TrustedKeyFiles(const py::handle& h) {
  std::vector<std::string> out;
  if (py::isinstance<py::str>(h)) {
    for (const std::string& item : SplitCommaList(h.cast<std::string>())) {
      out.push_back(PathArg(py::str(item), "trusted_keys"));
    }
  } else if (py::isinstance<py::bytes>(h) ||
             py::isinstance(h, py::module_::import("os").attr("PathLike"))) {
    out.push_back(PathArg(h, "trusted_keys"));
  } else if (py::isinstance<py::sequence>(h)) {
    for (const py::handle item : py::reinterpret_borrow<py::sequence>(h)) {
      out.push_back(PathArg(item, "trusted_keys"));
    }
  } else {
    throw py::type_error(
        "trusted_keys: expected PEM public key files (a path, a list of paths "
        "or a comma-separated str), got " +
        TypeName(h));
  }
  if (out.empty()) {
    throw py::value_error(
        "trusted_keys: no key file given; a map is then checked against no key at all. Give "
        "at least one PEM public key file, or trusted_keys=None for no signature check");
  }
  return out;
}

PyMap ReadMap(const py::object& path_arg, py::object channels, bool verify_checksums,
              py::object trusted_keys) {
  const std::string path = PathArg(path_arg, "path");
  mpr::map::ReadOptions o;
  if (!channels.is_none()) o.channels = ChannelList(channels, "channels");
  if (!trusted_keys.is_none()) {
    o.trusted_keys = Unwrap(mpr::map::ReadTrustedKeys(TrustedKeyFiles(trusted_keys)));
  }
  o.verify_checksums = verify_checksums;
  mpr::map::Result<mpr::map::RouteMap> map = Status::Internal("not read");
  mpr::map::Result<std::pair<int, int>> file_version = Status::Internal("not read");
  WithoutGil([&] {
    map = mpr::map::ReadRouteMap(path, o);
    // The file's own version (the reader brings older content up to date in memory).
    if (map.ok()) file_version = mpr::map::ReadMapSchemaVersion(path);
  });
  PyMap p = ToPyMap(Unwrap(std::move(map)), path);
  const std::pair<int, int> version = Unwrap(std::move(file_version));
  p.schema_major = version.first;
  p.schema_minor = version.second;
  return p;
}

// A numpy uint8 array as a cv::Mat sharing its memory (the array must outlive the Mat).
// color: HxWx3 (BGR); infrared: HxW; depth: HxW uint8 or uint16.
cv::Mat MatFromArray(const py::array& a, const char* what, bool allow_u16) {
  const auto dt = a.dtype();
  const bool u8 = IsDtype<uint8_t>(dt);
  const bool u16 = IsDtype<uint16_t>(dt);
  if (!u8 && !(allow_u16 && u16)) {
    throw py::type_error(std::string(what) + ": expected a numpy uint8" +
                         (allow_u16 ? " or uint16" : "") + " array, got dtype " +
                         py::str(static_cast<py::handle>(dt)).cast<std::string>());
  }
  if (!(a.flags() & py::array::c_style)) {
    throw py::value_error(std::string(what) +
                          ": the array must be C-contiguous "
                          "(numpy.ascontiguousarray)");
  }
  const int depth = u8 ? CV_8U : CV_16U;
  std::string shape = "(";
  for (py::ssize_t k = 0; k < a.ndim(); ++k) {
    shape += (k ? ", " : "") + std::to_string(a.shape(k));
  }
  shape += a.ndim() == 1 ? ",)" : ")";
  if ((a.ndim() == 2 || a.ndim() == 3) && (a.shape(0) == 0 || a.shape(1) == 0)) {
    throw py::value_error(std::string(what) + ": an empty image, shape " + shape);
  }
  constexpr py::ssize_t kMaxSide = std::numeric_limits<int>::max();  // cv::Mat's rows, cols
  if (a.ndim() >= 2 && (a.shape(0) > kMaxSide || a.shape(1) > kMaxSide)) {
    throw py::value_error(std::string(what) + ": an image of shape " + shape +
                          " has a side beyond what an image can hold (2^31 - 1)");
  }
  if (a.ndim() == 2) {
    return cv::Mat(static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1)),
                   CV_MAKETYPE(depth, 1), const_cast<void*>(a.data()));
  }
  if (a.ndim() == 3 && (a.shape(2) == 1 || a.shape(2) == 3 || a.shape(2) == 4)) {
    return cv::Mat(static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1)),
                   CV_MAKETYPE(depth, static_cast<int>(a.shape(2))), const_cast<void*>(a.data()));
  }
  throw py::value_error(std::string(what) +
                        ": expected shape (H, W) or (H, W, C) with C = 1, 3 or 4, got " + shape);
}

bool IsPath(const py::handle& h) {
  return py::isinstance<py::str>(h) || py::isinstance<py::bytes>(h) ||
         py::isinstance(h, py::module_::import("os").attr("PathLike"));
}

// One image argument: an array (shared as `mat`, kept alive by `keep`) or a file to load,
// which is decoded with the GIL released (LoadPaths).
struct ImageInput {
  cv::Mat* target = nullptr;
  std::string path;
  mpr::match::Modality modality = mpr::match::Modality::kColor;
};

void ImageArg(const py::object& h, mpr::match::Modality modality, const char* what,
              std::vector<py::array>* keep, cv::Mat* target, std::vector<ImageInput>* paths) {
  if (h.is_none()) return;
  if (IsPath(h)) {
    paths->push_back({target, PathArg(h, what), modality});
    return;
  }
  if (!py::isinstance<py::array>(h)) {
    throw py::type_error(std::string(what) + ": expected a numpy array or an image path, got " +
                         TypeName(h));
  }
  keep->push_back(py::reinterpret_borrow<py::array>(h));
  *target = MatFromArray(keep->back(), what, modality == mpr::match::Modality::kDepth);
}

// Decodes the files; call without the GIL. The first failure is returned.
Status LoadPaths(const std::vector<ImageInput>& paths) {
  for (const ImageInput& p : paths) {
    mpr::map::Result<cv::Mat> img = mpr::match::LoadImage(p.path, p.modality);
    if (!img.ok()) return img.status();
    *p.target = std::move(img).value();
  }
  return Status::Ok();
}

double FixNumber(const py::handle& h, const std::string& what) {
  if (h.is_none()) return mpr::map::kNaN;
  if (py::isinstance<py::str>(h) || py::isinstance<py::bytes>(h)) {
    throw py::type_error(what + ": expected a number or None, got " + TypeName(h));
  }
  return Cast<double>(h, what, "a number or None");
}

mpr::map::GnssFix FixArg(const py::object& fix) {
  mpr::map::GnssFix f;
  if (fix.is_none()) return f;
  if (py::isinstance<py::dict>(fix)) {
    py::dict d = fix;
    for (auto item : d) {
      const std::string k = py::str(item.first);
      const double v = FixNumber(item.second, "fix['" + k + "']");
      if (k == "lat_deg")
        f.lat_deg = v;
      else if (k == "lon_deg")
        f.lon_deg = v;
      else if (k == "alt_m")
        f.alt_m = v;
      else if (k == "accuracy_m")
        f.accuracy_m = v;
      else
        throw py::value_error("fix: unknown key '" + k +
                              "' (known: lat_deg, lon_deg, alt_m, accuracy_m)");
    }
    if (!d.contains("lat_deg") || !d.contains("lon_deg")) {
      throw py::value_error("fix: needs lat_deg and lon_deg");
    }
  } else {
    if (!py::isinstance<py::sequence>(fix) || py::isinstance<py::str>(fix) ||
        py::isinstance<py::bytes>(fix)) {
      throw py::type_error(
          "fix: expected None, (lat_deg, lon_deg[, alt_m[, accuracy_m]]) or a dict with "
          "those keys, got " +
          TypeName(fix));
    }
    std::vector<double> t;
    for (const py::handle item : py::reinterpret_borrow<py::sequence>(fix)) {
      t.push_back(FixNumber(item, "fix[" + std::to_string(t.size()) + "]"));
    }
    if (t.size() < 2 || t.size() > 4) {
      throw py::value_error("fix: expected (lat_deg, lon_deg[, alt_m[, accuracy_m]]), got " +
                            std::to_string(t.size()) + " values");
    }
    f.lat_deg = t[0];
    f.lon_deg = t[1];
    if (t.size() > 2) f.alt_m = t[2];
    if (t.size() > 3) f.accuracy_m = t[3];
  }
  // A fix given is a position: NaN would silently match ungated (None means no fix).
  if (!(f.lat_deg >= -90 && f.lat_deg <= 90 && f.lon_deg >= -180 && f.lon_deg <= 180)) {
    throw py::value_error("fix: lat_deg " + mpr::map::Num(f.lat_deg) + ", lon_deg " +
                          mpr::map::Num(f.lon_deg) +
                          " is no position (latitude in [-90, 90], longitude in [-180, 180]; "
                          "fix=None for no fix)");
  }
  // As the CLI's fixes: an accuracy is a 1-sigma radius, finite and > 0 (None = unknown); a
  // negative or infinite one would silently change the gate's width.
  if (!std::isnan(f.accuracy_m) && !(std::isfinite(f.accuracy_m) && f.accuracy_m > 0)) {
    throw py::value_error("fix: accuracy_m " + mpr::map::Num(f.accuracy_m) +
                          " must be finite and > 0 metres (None for unknown)");
  }
  if (!std::isnan(f.alt_m) && !std::isfinite(f.alt_m)) {
    throw py::value_error("fix: alt_m " + mpr::map::Num(f.alt_m) +
                          " must be finite (None for "
                          "unknown)");
  }
  return f;
}

class PyMatcher {
 public:
  PyMatcher(const py::object& path_arg, const py::kwargs& kw) {
    const std::string path = PathArg(path_arg, "path");
    mpr::match::MapViewOptions vo;
    mpr::match::MatcherOptions mo;
    for (auto item : kw) {
      const std::string k = py::str(item.first);
      py::handle v = item.second;
      auto number = [&] { return Cast<double>(v, k, "a number"); };
      auto integer = [&] { return Cast<int64_t>(v, k, "an int"); };
      auto small_int = [&] {
        const int64_t x = integer();
        if (x < std::numeric_limits<int>::min() || x > std::numeric_limits<int>::max()) {
          throw py::value_error(k + ": " + std::to_string(x) + " is out of range");
        }
        return static_cast<int>(x);
      };
      auto flag = [&] {
        if (!py::isinstance<py::bool_>(v)) {
          throw py::type_error(k + ": expected True or False, got " + TypeName(v));
        }
        return v.cast<bool>();
      };
      auto text = [&] {
        if (!py::isinstance<py::str>(v)) {
          throw py::type_error(k + ": expected a str, got " + TypeName(v));
        }
        return v.cast<std::string>();
      };
      if (k == "channels") {
        if (v.is_none()) continue;  // None = every channel of the map, as for read_map
        vo.channels = ChannelList(v, "channels");
      } else if (k == "weights") {
        mo.weights = Cast<std::map<std::string, double>>(v, k, "a dict channel -> weight");
      } else if (k == "n_q") {
        mo.n_q = small_int();
      } else if (k == "v_min") {
        mo.v_min = number();
      } else if (k == "v_max") {
        mo.v_max = number();
      } else if (k == "threshold") {
        mo.threshold = number();
      } else if (k == "decision") {
        mo.decision = Unwrap(mpr::match::ParseDecisionRule(text()));
      } else if (k == "confidence_threshold") {
        mo.confidence_threshold = number();
      } else if (k == "gnss_radius_m") {
        mo.gnss_radius_m = number();
      } else if (k == "gnss_gating") {
        mo.gnss_gating = flag();
      } else if (k == "gnss_accuracy_sigma") {
        mo.gnss_accuracy_sigma = number();
      } else if (k == "search") {
        mo.search = Unwrap(mpr::match::ParseSearchMode(text()));
      } else if (k == "ann_ef_search") {
        mo.ann_ef_search = small_int();
      } else if (k == "ann_min_frames") {
        mo.ann_min_frames = integer();
      } else if (k == "top_k") {
        mo.top_k = small_int();
      } else if (k == "margin_radius_frames") {
        mo.margin_radius_frames = integer();
      } else if (k == "stationary_fraction") {
        mo.stationary_fraction = number();
      } else if (k == "verify_checksums") {
        vo.verify_checksums = flag();
      } else if (k == "trusted_keys") {
        if (!v.is_none()) {
          vo.trusted_keys = Unwrap(mpr::map::ReadTrustedKeys(TrustedKeyFiles(v)));
        }
      } else {
        throw py::type_error(
            "Matcher: unknown option '" + k +
            "' (known: channels, weights, n_q, v_min, v_max, threshold, decision, "
            "confidence_threshold, gnss_radius_m, gnss_gating, gnss_accuracy_sigma, search, "
            "ann_ef_search, ann_min_frames, top_k, margin_radius_frames, stationary_fraction, "
            "verify_checksums, trusted_keys)");
      }
    }
    mpr::map::Result<mpr::match::Matcher> m = Status::Internal("not created");
    WithoutGil([&] {
      auto view = mpr::match::MapView::Open(path, vo);
      m = view.ok() ? mpr::match::Matcher::Create(*view, mo) : view.status();
    });
    matcher_ = std::make_shared<mpr::match::Matcher>(Unwrap(std::move(m)));
  }

  py::object Push(const py::object& image, const py::object& fix, const py::object& depth,
                  const py::object& infrared, const std::string& id) {
    std::vector<py::array> keep;
    std::vector<ImageInput> paths;
    mpr::match::QueryFrame q;
    q.id = id;
    ImageArg(image, mpr::match::Modality::kColor, "image", &keep, &q.color, &paths);
    ImageArg(depth, mpr::match::Modality::kDepth, "depth", &keep, &q.depth, &paths);
    ImageArg(infrared, mpr::match::Modality::kInfrared, "infrared", &keep, &q.infrared, &paths);
    q.fix = FixArg(fix);
    // Files are decoded without the GIL (a large JPEG takes a good part of a second) and
    // outside the matcher's mutex (other threads' pushes go on meanwhile).
    mpr::match::MatchResult r;
    WithoutGil([&] {
      const Status loaded = LoadPaths(paths);
      if (!loaded.ok()) {
        r.status = mpr::match::MatchStatus::kError;
        r.error = loaded;
        return;
      }
      std::lock_guard<std::mutex> lock(mu_);
      if (!matcher_) {
        r.status = mpr::match::MatchStatus::kError;
        r.error = Closed();
        return;
      }
      r = matcher_->Push(q);
    });
    return Finish(r);
  }

  py::object PushDescriptors(const py::dict& descriptors, const py::object& fix,
                             const std::string& id) {
    const std::shared_ptr<mpr::match::Matcher> live = Live();  // alive for this call
    const std::vector<std::string> enabled = live->channels();
    std::map<std::string, mpr::match::Descriptor> d;
    for (auto item : descriptors) {
      const std::string given = py::str(item.first);
      // An alias ("ldb/ir") is the channel's canonical name ("ldb/infrared"), as the matcher
      // takes it: the row goes under that name (an empty row under the alias would replace it).
      std::string name = given;
      if (auto c = mpr::match::ParseChannelName(given); c.ok()) name = c->ToString();
      py::handle v = item.second;
      const std::string what = "descriptors['" + given + "']";
      // Only the rows of enabled channels are read; the matcher ignores the others (map
      // channels not enabled) or names a misspelt one, whatever the row holds.
      if (std::find(enabled.begin(), enabled.end(), name) == enabled.end()) {
        d[given];
        continue;
      }
      if (d.count(name) != 0) {
        throw py::value_error(what + ": channel " + name + " is given twice (under two names)");
      }
      mpr::match::Descriptor& out = d[name];
      const mpr::match::ChannelView* cv = live->view().FindChannel(name);
      if (cv == nullptr) continue;
      const bool bow = cv->metric() == mpr::match::Metric::kBowL1;
      if (bow != py::isinstance<py::dict>(v)) {
        throw py::type_error(
            what + ": " +
            (bow ? "a BoW channel takes a dict {'indices': words, 'data': weights}, got "
                 : std::string("this channel takes a 1-D ") +
                       (cv->metric() == mpr::match::Metric::kHamming ? "uint8" : "float32") +
                       " array, got ") +
            TypeName(v));
      }
      if (bow) {
        py::dict s = py::reinterpret_borrow<py::dict>(v);
        if (!s.contains("indices") || !s.contains("data")) {
          throw py::value_error(what + ": a BoW row needs 'indices' and 'data'");
        }
        py::array words = py::array::ensure(s["indices"]);
        py::array weights = py::array::ensure(s["data"]);
        const char wk = words ? words.dtype().kind() : '?';
        const char xk = weights ? weights.dtype().kind() : '?';
        if (!words || !(wk == 'i' || wk == 'u') || words.ndim() != 1) {
          throw py::type_error(what + ": 'indices' must be a 1-D sequence of integer word ids");
        }
        if (!weights || !(xk == 'f' || xk == 'i' || xk == 'u') || weights.ndim() != 1) {
          throw py::type_error(what + ": 'data' must be a 1-D sequence of numbers");
        }
        auto w = py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(words);
        auto x = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(weights);
        if (w.size() != x.size()) {
          throw py::value_error(what + ": 'indices' has " + std::to_string(w.size()) +
                                " entries but 'data' has " + std::to_string(x.size()));
        }
        for (py::ssize_t k = 0; k < w.size(); ++k) {
          const int64_t word = w.data()[k];
          if (word < 0 || word > std::numeric_limits<uint32_t>::max()) {
            throw py::value_error(what + ": word id " + std::to_string(word) +
                                  " is not a vocabulary word (ids are >= 0)");
          }
          out.bow.emplace_back(static_cast<uint32_t>(word), x.data()[k]);
        }
        continue;
      }
      py::array a = py::array::ensure(v);
      if (!a) throw py::type_error(what + ": expected a numpy array, got " + TypeName(v));
      // The element type the channel stores: bytes for Hamming, floats for L2 (a silent cast
      // would otherwise leave the other kind empty and the size error would hide why; an
      // integer row for an L2 channel is a mistake, not a descriptor).
      const bool want_bytes = cv->metric() == mpr::match::Metric::kHamming;
      const bool ok_type = want_bytes ? IsDtype<uint8_t>(a.dtype()) : a.dtype().kind() == 'f';
      if (!ok_type) {
        throw py::type_error(what + ": this channel takes " +
                             (want_bytes ? "a uint8 array (" : "a float32 array (") +
                             std::to_string(cv->dimension()) +
                             (want_bytes ? " bytes)" : " values)") + ", got dtype " +
                             std::string(py::str(a.dtype())));
      }
      if (a.ndim() != 1) {
        throw py::value_error(what + ": expected a 1-D row, got an array of " +
                              std::to_string(a.ndim()) + " dimensions");
      }
      if (want_bytes) {
        auto u = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(a);
        out.u8.assign(u.data(), u.data() + u.size());
      } else {
        auto f = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
        if (!f) throw py::type_error(what + ": not convertible to float32");
        out.f32.assign(f.data(), f.data() + f.size());
      }
    }
    const mpr::map::GnssFix f = FixArg(fix);
    mpr::match::MatchResult r;
    WithoutGil([&] {
      std::lock_guard<std::mutex> lock(mu_);
      if (!matcher_) {
        r.status = mpr::match::MatchStatus::kError;
        r.error = Closed();
        return;
      }
      r = matcher_->PushDescriptors(d, f);
    });
    if (r.status != mpr::match::MatchStatus::kError) r.query_id = id;
    return Finish(r);
  }

  void Reset() {
    WithoutGil([&] {  // As for a push: the GIL first, then the mutex.
      std::lock_guard<std::mutex> lock(mu_);
      if (matcher_) matcher_->Reset();
    });
    Check();
  }

  // Releases the map (its memory and file) now, or when a call that is looking at it ends;
  // later calls raise mpr.Error. Waits for a push running on another thread. Idempotent.
  void Close() {
    std::shared_ptr<mpr::match::Matcher> gone;
    {
      // Taken with the GIL held (so no reader holding the GIL sees the matcher go away under
      // it); safe because no thread waits for the GIL while holding the mutex.
      std::lock_guard<std::mutex> lock(mu_);
      gone = std::move(matcher_);
    }
    WithoutGil([&] { gone.reset(); });
  }

  std::vector<std::string> Channels() { return Live()->channels(); }
  int64_t NumFrames() { return Live()->view().num_frames(); }
  int64_t QueriesSinceReset() {
    int64_t n = -1;
    WithoutGil([&] {
      std::lock_guard<std::mutex> lock(mu_);  // Another thread's push may be counting.
      if (matcher_) n = matcher_->queries_since_reset();
    });
    Check();
    return n;
  }
  double MaxFullWindowConfidence() { return Live()->max_full_window_confidence(); }
  py::dict Options() {
    const std::shared_ptr<mpr::match::Matcher> live = Live();
    const auto& o = live->options();
    py::dict d;
    d["channels"] = o.channels;
    d["weights"] = o.weights;
    d["n_q"] = *o.n_q;
    d["v_min"] = *o.v_min;
    d["v_max"] = *o.v_max;
    d["threshold"] = *o.threshold;
    d["decision"] = mpr::match::DecisionRuleName(o.decision);
    d["confidence_threshold"] = *o.confidence_threshold;
    d["gnss_radius_m"] = *o.gnss_radius_m;
    d["gnss_gating"] = o.gnss_gating;
    d["gnss_accuracy_sigma"] = o.gnss_accuracy_sigma;
    d["search"] = mpr::match::SearchModeName(o.search);
    d["ann_ef_search"] = o.ann_ef_search;
    d["ann_min_frames"] = o.ann_min_frames;
    d["top_k"] = o.top_k;
    d["margin_radius_frames"] = o.margin_radius_frames;
    d["stationary_fraction"] = o.stationary_fraction;
    return d;
  }

 private:
  py::object Finish(const mpr::match::MatchResult& r) {
    if (r.status == mpr::match::MatchStatus::kError) Raise(r.error);
    return JsonToPy(mpr::match::MatchResultToJson(r));
  }

  static Status Closed() {
    return Status::InvalidArgument("the matcher is closed (Matcher.close() or a with block)");
  }
  // Raises mpr.Error if closed.
  void Check() {
    if (!matcher_) Raise(Closed());
  }
  // The matcher, kept alive by the returned reference for a call that holds the GIL while it
  // looks at it (a close() meanwhile takes effect when the call ends); mpr.Error if closed.
  std::shared_ptr<mpr::match::Matcher> Live() {
    Check();
    return matcher_;
  }

  // Shared so that a call holding the GIL keeps the matcher it looked at alive: Python code
  // it runs (a row's __array__, a key's __str__, a garbage collection) may call close().
  std::shared_ptr<mpr::match::Matcher> matcher_;
  std::mutex mu_;
};

py::array LoadImagePy(const py::object& path, const std::string& modality) {
  const auto m = Unwrap(mpr::match::ParseModality(modality));
  const std::string p = PathArg(path, "path");
  cv::Mat img;
  std::vector<ImageInput> input = {{&img, p, m}};
  const Status loaded = WithoutGil([&] { return LoadPaths(input); });
  if (!loaded.ok()) Raise(loaded);
  const bool u16 = img.depth() == CV_16U;
  std::vector<py::ssize_t> shape = {img.rows, img.cols};
  if (img.channels() > 1) shape.push_back(img.channels());
  py::array out = u16 ? py::array(py::dtype::of<uint16_t>(), shape)
                      : py::array(py::dtype::of<uint8_t>(), shape);
  const size_t row = img.cols * img.elemSize();
  for (int y = 0; y < img.rows; ++y) {
    std::memcpy(static_cast<char*>(out.mutable_data()) + y * row, img.ptr(y), row);
  }
  return out;
}

}  // namespace

PYBIND11_MODULE(mpr, m) {
  m.doc() =
      "mpr: multimodal visual place recognition route maps (after OpenMPR).\n\n"
      "read_map(path) loads a route map into numpy arrays; Matcher(path, **options) runs the\n"
      "online matcher frame by frame. Library errors raise mpr.Error (message = the library's\n"
      "message, .code = its status code name). The GIL is released while reading and matching.";
  ErrorType() = py::reinterpret_steal<py::object>(
      PyErr_NewException("mpr.Error", PyExc_RuntimeError, nullptr));
  m.attr("Error") = ErrorType();

  py::class_<PyMap>(m, "RouteMap",
                    "A route map read by read_map: copies of the file's content as numpy "
                    "arrays, lists and dicts.")
      .def_property_readonly("path", [](py::handle self) { return FsStr(Self<PyMap>(self).path); })
      .def_property_readonly("num_frames", FieldOf(&PyMap::num_frames))
      .def_property_readonly(
          "schema_version",
          [](py::handle self) {
            const PyMap& p = Self<PyMap>(self);
            return py::make_tuple(p.schema_major, p.schema_minor);
          },
          "(major, minor) of the file as stored; the reader brings older content up to date")
      .def_property_readonly("image_width", FieldOf(&PyMap::image_width), "Working image width, px")
      .def_property_readonly("image_height", FieldOf(&PyMap::image_height),
                             "Working image height, px")
      .def_property_readonly("utm_zone", FieldOf(&PyMap::utm_zone),
                             "UTM zone 1..60 of easting/northing, 0 = no fixes")
      .def_property_readonly("utm_north", FieldOf(&PyMap::utm_north))
      .def_property_readonly("frame_ids", FieldOf(&PyMap::frame_ids),
                             "Per frame: its id (list of str)")
      .def_property_readonly("color_sources", FieldOf(&PyMap::color_sources),
                             "Per frame: the color image's name as stored ('' if dropped)")
      .def_property_readonly("lat_deg", FieldOf(&PyMap::lat_deg),
                             "float64 (N,), WGS84 degrees, NaN = no fix")
      .def_property_readonly("lon_deg", FieldOf(&PyMap::lon_deg),
                             "float64 (N,), WGS84 degrees, NaN = no fix")
      .def_property_readonly("alt_m", FieldOf(&PyMap::alt_m), "float64 (N,), metres, NaN = unknown")
      .def_property_readonly("accuracy_m", FieldOf(&PyMap::accuracy_m),
                             "float64 (N,), metres, NaN = unknown")
      .def_property_readonly("easting_m", FieldOf(&PyMap::easting_m),
                             "float64 (N,), UTM in utm_zone, metres")
      .def_property_readonly("northing_m", FieldOf(&PyMap::northing_m),
                             "float64 (N,), UTM in utm_zone, metres")
      .def_property_readonly("timestamp_s", FieldOf(&PyMap::timestamp_s),
                             "float64 (N,), seconds, NaN = unknown")
      .def_property_readonly("segment", FieldOf(&PyMap::segment),
                             "int32 (N,), segment index of each frame")
      .def_property_readonly("segments", FieldOf(&PyMap::segments),
                             "list of dicts: name, first_frame, frame_count, source")
      .def_property_readonly(
          "channels", FieldOf(&PyMap::channels),
          "dict name -> rows (one per frame): float32 (N, D) for L2 channels (decoded "
          "for q8/q4 channels), uint8 "
          "(N, bytes) for Hamming channels; a BoW channel is a CSR dict {'indptr': "
          "int64 (N+1,), 'indices': uint32 word ids, 'data': float32 weights, "
          "'shape': (N, words)}: row r is indices/data[indptr[r]:indptr[r+1]]")
      .def_property_readonly(
          "channel_info", FieldOf(&PyMap::channel_info),
          "dict name -> {kind, modality, metric, dimension, storage, params}; storage "
          "is float32, q8, q4 (L2), binary (Hamming) or sparse (BoW)")
      .def_property_readonly("matcher_params", FieldOf(&PyMap::matcher_params),
                             "dict: weights, n_q, v_min, v_max, threshold, gnss_radius_m")
      .def_property_readonly(
          "provenance", FieldOf(&PyMap::provenance),
          "list of dicts, one per build, merge or rewrite (maptrim, mapcalibrate, mapindex)")
      .def_property_readonly("vocabulary_fingerprint", FieldOf(&PyMap::vocabulary_fingerprint))
      .def("__repr__", [](py::handle self) {
        const PyMap& p = Self<PyMap>(self);
        return FsStr("<mpr.RouteMap '" + p.path + "': " + std::to_string(p.num_frames) +
                     " frames, " + std::to_string(py::len(p.channels)) + " channels>");
      });

  m.def("read_map", &ReadMap, py::arg("path"), py::arg("channels") = py::none(),
        py::arg("verify_checksums").noconvert() = true, py::arg("trusted_keys") = py::none(),
        "Reads a route map file (path: str, bytes or os.PathLike; all channels, or only "
        "`channels`: a non-empty list or comma-separated str). trusted_keys: PEM Ed25519 "
        "public key files (a path, a list, or comma-separated; at least one); if given, a map "
        "not signed by one of them (mapsign) is refused before HDF5 opens it.");

  m.def("load_image", &LoadImagePy, py::arg("path"), py::arg("modality") = "color",
        "Loads an image as the matcher does: color -> uint8 (H, W, 3) BGR, infrared -> uint8 "
        "(H, W), depth -> uint16 or uint8 (H, W).");

  py::class_<PyMatcher>(
      m, "Matcher",
      "Matcher(path, **options): the online matcher over the map at `path`.\n"
      "Options (unset = the map's stored value): channels, weights (dict), n_q, "
      "v_min, v_max, threshold, decision ('calibrated', the default, or 'paper'), "
      "confidence_threshold (the calibrated decision's), gnss_radius_m, gnss_gating (bool), "
      "gnss_accuracy_sigma, search ('auto', 'exact' or 'ann': how ungated queries search; each "
      "result's 'search' says which path it took), ann_ef_search, ann_min_frames, top_k, "
      "margin_radius_frames, stationary_fraction (calibrated decision: a query within this "
      "fraction of the map's typical frame step of the last query that entered the window is "
      "stationary, in [0, 1), 0 = off), verify_checksums, trusted_keys "
      "(PEM public key files: only maps signed by one of them are opened).\n"
      "Calls on one Matcher are serialised; use one Matcher per walk.")
      .def(py::init<const py::object&, const py::kwargs&>(), py::arg("path"))
      .def("push", OnSelf(&PyMatcher::Push), py::arg("image"), py::arg("fix") = py::none(),
           py::arg("depth") = py::none(), py::arg("infrared") = py::none(), py::arg("id") = "",
           "Matches one query frame. image: numpy uint8 (H, W, 3) BGR array or image path "
           "(str, bytes or os.PathLike; decoded with the GIL released); "
           "fix: None, (lat_deg, lon_deg[, alt_m[, accuracy_m]]) or a dict with those keys "
           "(None for an unknown altitude or accuracy; lat_deg, lon_deg finite and in range, "
           "else ValueError). Returns the per-query result as a dict (status, best_frame, "
           "frame_index, score, lat_deg, ...: mapmatch's JSON-line fields). Wrong Python types "
           "raise TypeError, bad values ValueError, what the library refuses (an unreadable "
           "image, a closed matcher) mpr.Error; each leaves the walk unchanged.")
      .def("push_descriptors", OnSelf(&PyMatcher::PushDescriptors), py::arg("descriptors"),
           py::arg("fix") = py::none(), py::arg("id") = "",
           "Matches precomputed descriptors: dict channel -> 1-D float32 (D,) / uint8 (bytes,) "
           "row, or for BoW {'indices': integer word ids, 'data': weights}, under canonical "
           "channel names (rows of map channels not enabled are ignored, whatever they hold; a "
           "misspelt name, the wrong dtype or shape or a non-finite float raise). id is echoed "
           "as the result's query_id. Returns the result dict.")
      .def("reset", OnSelf(&PyMatcher::Reset), "Starts a new walk (the next query is index 0).")
      .def("close", OnSelf(&PyMatcher::Close),
           "Releases the map now (memory and file; waits for a push on another thread); "
           "later calls raise mpr.Error. Also done by a with block's end. Idempotent.")
      .def("__enter__",
           [](py::object self) {
             Self<PyMatcher>(self);
             return self;
           })
      .def("__exit__",
           [](py::handle self, const py::object&, const py::object&, const py::object&) {
             Self<PyMatcher>(self).Close();
             return false;
           })
      .def_property_readonly("channels", OnSelf(&PyMatcher::Channels))
      .def_property_readonly("num_frames", OnSelf(&PyMatcher::NumFrames))
      .def_property_readonly("queries_since_reset", OnSelf(&PyMatcher::QueriesSinceReset))
      .def_property_readonly("max_full_window_confidence",
                             OnSelf(&PyMatcher::MaxFullWindowConfidence),
                             "Calibrated decision: the highest confidence a full-window ungated "
                             "query can get on this map (nan under the paper's rule)")
      .def_property_readonly("options", OnSelf(&PyMatcher::Options), "The resolved options");
}
