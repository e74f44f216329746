// The `mpr` Python module (pybind11): read a route map into numpy arrays and run the online
// matcher from Python. The contract, as Python users see it, is in the module and function
// docstrings below and in README.md ("Python").
//
// Why it looks like this:
// - Errors: every library Status that is not OK becomes `mpr.Error` (a RuntimeError) whose
//   message is the library's message unchanged and whose `code` attribute is the StatusCode
//   name ("not found", "corrupt", ...). Wrong Python types are TypeError / ValueError.
// - The GIL is released while a map is read and while a frame is matched (extraction and
//   matching are pure C++), so other Python threads run meanwhile. A Matcher is not
//   thread-safe (it holds the walk): each PyMatcher serialises its own calls with a mutex,
//   taken after the GIL has been released (never the other way round, so no deadlock).
// - Results are the per-query output of mapmatch (MatchResultToJson) turned into a dict, so the
//   Python fields are exactly the JSON-line fields, NaN as None.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <string>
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

py::object& ErrorType() {
  static py::object* type = nullptr;  // Set once at import; lives as long as the module.
  if (!type) type = new py::object();
  return *type;
}

[[noreturn]] void Raise(const Status& s) {
  py::object error = ErrorType()(s.message());
  error.attr("code") = mpr::map::StatusCodeName(s.code());
  PyErr_SetObject(ErrorType().ptr(), error.ptr());
  throw py::error_already_set();
}

template <typename T>
T Unwrap(mpr::map::Result<T> r) {
  if (!r.ok()) Raise(r.status());
  return std::move(r).value();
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
    p.frame_ids.append(f.id);
    p.color_sources.append(f.color_source);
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
    d["name"] = s.name;
    d["first_frame"] = s.first_frame;
    d["frame_count"] = s.frame_count;
    d["source"] = s.source;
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
      i["path"] = in.path;
      i["sha256"] = in.sha256;
      inputs.append(i);
    }
    d["inputs"] = inputs;
    d["skipped_frames"] = pr.skipped_frames;
    p.provenance.append(d);
  }
  p.vocabulary_fingerprint =
      m.vocabulary.fingerprint.empty() ? py::none() : py::object(py::str(m.vocabulary.fingerprint));
  return p;
}

std::vector<std::string> ChannelList(const py::handle& h, const char* what) {
  if (py::isinstance<py::str>(h)) {
    std::vector<std::string> out;
    std::string s = h.cast<std::string>(), item;
    for (size_t a = 0; a <= s.size(); ++a) {
      if (a == s.size() || s[a] == ',') {
        if (!item.empty()) out.push_back(item);
        item.clear();
      } else if (s[a] != ' ') {
        item += s[a];
      }
    }
    return out;
  }
  try {
    return h.cast<std::vector<std::string>>();
  } catch (const py::cast_error&) {
    throw py::type_error(std::string(what) +
                         ": expected a list of channel names or a "
                         "comma-separated string");
  }
}

PyMap ReadMap(const std::string& path, py::object channels, bool verify_checksums,
              py::object trusted_keys) {
  mpr::map::ReadOptions o;
  if (!channels.is_none()) o.channels = ChannelList(channels, "channels");
  if (!trusted_keys.is_none()) {
    o.trusted_keys = Unwrap(mpr::map::ReadTrustedKeys(ChannelList(trusted_keys, "trusted_keys")));
  }
  o.verify_checksums = verify_checksums;
  mpr::map::Result<mpr::map::RouteMap> r = Status::Internal("not read");
  {
    py::gil_scoped_release release;
    r = mpr::map::ReadRouteMap(path, o);
  }
  return ToPyMap(Unwrap(std::move(r)), path);
}

// A numpy uint8 array as a cv::Mat sharing its memory (the array must outlive the Mat).
// color: HxWx3 (BGR); infrared: HxW; depth: HxW uint8 or uint16.
cv::Mat MatFromArray(const py::array& a, const char* what, bool allow_u16) {
  const auto dt = a.dtype();
  const bool u8 = dt.is(py::dtype::of<uint8_t>());
  const bool u16 = dt.is(py::dtype::of<uint16_t>());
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
  if (a.ndim() == 2) {
    return cv::Mat(static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1)),
                   CV_MAKETYPE(depth, 1), const_cast<void*>(a.data()));
  }
  if (a.ndim() == 3 && (a.shape(2) == 1 || a.shape(2) == 3 || a.shape(2) == 4)) {
    return cv::Mat(static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1)),
                   CV_MAKETYPE(depth, static_cast<int>(a.shape(2))), const_cast<void*>(a.data()));
  }
  throw py::value_error(std::string(what) + ": expected shape (H, W) or (H, W, C), got " +
                        std::to_string(a.ndim()) + " dimensions");
}

bool IsPath(const py::handle& h) {
  return py::isinstance<py::str>(h) ||
         py::isinstance(h, py::module_::import("os").attr("PathLike"));
}

// image: numpy array or a path; keeps `keep` alive for the Mat's lifetime.
cv::Mat ImageArg(const py::object& h, mpr::match::Modality modality, const char* what,
                 std::vector<py::array>* keep) {
  if (h.is_none()) return {};
  if (IsPath(h)) {
    const std::string p = py::str(py::module_::import("os").attr("fspath")(h));
    return Unwrap(mpr::match::LoadImage(p, modality));
  }
  if (!py::isinstance<py::array>(h)) {
    throw py::type_error(std::string(what) + ": expected a numpy array or an image path");
  }
  keep->push_back(py::reinterpret_borrow<py::array>(h));
  return MatFromArray(keep->back(), what, modality == mpr::match::Modality::kDepth);
}

mpr::map::GnssFix FixArg(const py::object& fix) {
  mpr::map::GnssFix f;
  if (fix.is_none()) return f;
  if (py::isinstance<py::dict>(fix)) {
    py::dict d = fix;
    for (auto item : d) {
      const std::string k = py::str(item.first);
      const double v = item.second.is_none() ? mpr::map::kNaN : item.second.cast<double>();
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
    auto t = fix.cast<std::vector<double>>();
    if (t.size() < 2 || t.size() > 4) {
      throw py::value_error("fix: expected (lat_deg, lon_deg[, alt_m[, accuracy_m]])");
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
  PyMatcher(const std::string& path, const py::kwargs& kw) {
    mpr::match::MapViewOptions vo;
    mpr::match::MatcherOptions mo;
    for (auto item : kw) {
      const std::string k = py::str(item.first);
      py::handle v = item.second;
      if (k == "channels") {
        vo.channels = ChannelList(v, "channels");
      } else if (k == "weights") {
        mo.weights = v.cast<std::map<std::string, double>>();
      } else if (k == "n_q") {
        mo.n_q = v.cast<int>();
      } else if (k == "v_min") {
        mo.v_min = v.cast<double>();
      } else if (k == "v_max") {
        mo.v_max = v.cast<double>();
      } else if (k == "threshold") {
        mo.threshold = v.cast<double>();
      } else if (k == "decision") {
        mo.decision = Unwrap(mpr::match::ParseDecisionRule(v.cast<std::string>()));
      } else if (k == "confidence_threshold") {
        mo.confidence_threshold = v.cast<double>();
      } else if (k == "gnss_radius_m") {
        mo.gnss_radius_m = v.cast<double>();
      } else if (k == "gnss_gating") {
        mo.gnss_gating = v.cast<bool>();
      } else if (k == "gnss_accuracy_sigma") {
        mo.gnss_accuracy_sigma = v.cast<double>();
      } else if (k == "search") {
        mo.search = Unwrap(mpr::match::ParseSearchMode(v.cast<std::string>()));
      } else if (k == "ann_ef_search") {
        mo.ann_ef_search = v.cast<int>();
      } else if (k == "ann_min_frames") {
        mo.ann_min_frames = v.cast<int64_t>();
      } else if (k == "top_k") {
        mo.top_k = v.cast<int>();
      } else if (k == "margin_radius_frames") {
        mo.margin_radius_frames = v.cast<int64_t>();
      } else if (k == "verify_checksums") {
        vo.verify_checksums = v.cast<bool>();
      } else if (k == "trusted_keys") {
        vo.trusted_keys = Unwrap(mpr::map::ReadTrustedKeys(ChannelList(v, "trusted_keys")));
      } else {
        throw py::type_error(
            "Matcher: unknown option '" + k +
            "' (known: channels, weights, n_q, v_min, v_max, threshold, decision, "
            "confidence_threshold, gnss_radius_m, gnss_gating, gnss_accuracy_sigma, search, "
            "ann_ef_search, ann_min_frames, top_k, margin_radius_frames, verify_checksums, "
            "trusted_keys)");
      }
    }
    mpr::map::Result<mpr::match::Matcher> m = Status::Internal("not created");
    {
      py::gil_scoped_release release;
      auto view = mpr::match::MapView::Open(path, vo);
      if (!view.ok()) {
        m = view.status();
      } else {
        m = mpr::match::Matcher::Create(*view, mo);
      }
    }
    matcher_ = std::make_unique<mpr::match::Matcher>(Unwrap(std::move(m)));
  }

  py::object Push(const py::object& image, const py::object& fix, const py::object& depth,
                  const py::object& infrared, const std::string& id) {
    std::vector<py::array> keep;
    mpr::match::QueryFrame q;
    q.id = id;
    q.color = ImageArg(image, mpr::match::Modality::kColor, "image", &keep);
    q.depth = ImageArg(depth, mpr::match::Modality::kDepth, "depth", &keep);
    q.infrared = ImageArg(infrared, mpr::match::Modality::kInfrared, "infrared", &keep);
    q.fix = FixArg(fix);
    mpr::match::MatchResult r;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mu_);
      r = matcher_->Push(q);
    }
    return Finish(r);
  }

  py::object PushDescriptors(const py::dict& descriptors, const py::object& fix) {
    std::map<std::string, mpr::match::Descriptor> d;
    for (auto item : descriptors) {
      const std::string name = py::str(item.first);
      mpr::match::Descriptor& out = d[name];
      py::handle v = item.second;
      if (py::isinstance<py::dict>(v)) {  // BoW: {"indices": words, "data": weights}
        py::dict s = py::reinterpret_borrow<py::dict>(v);
        if (!s.contains("indices") || !s.contains("data")) {
          throw py::value_error("descriptors['" + name +
                                "']: a BoW row needs 'indices' and 'data'");
        }
        auto w = s["indices"].cast<std::vector<uint32_t>>();
        auto x = s["data"].cast<std::vector<float>>();
        if (w.size() != x.size()) {
          throw py::value_error("descriptors['" + name + "']: 'indices' has " +
                                std::to_string(w.size()) + " entries but 'data' has " +
                                std::to_string(x.size()));
        }
        for (size_t k = 0; k < w.size(); ++k) out.bow.emplace_back(w[k], x[k]);
        continue;
      }
      py::array a = py::array::ensure(v);
      if (!a) throw py::type_error("descriptors['" + name + "']: expected a numpy array");
      // The element type the channel stores: bytes for Hamming, floats for L2 (a silent cast
      // would otherwise leave the other kind empty and the size error would hide why).
      if (const mpr::match::ChannelView* cv = matcher_->view().FindChannel(name)) {
        if (cv->metric() == mpr::match::Metric::kBowL1) {
          throw py::type_error("descriptors['" + name +
                               "']: a BoW channel takes a dict {'indices': words, 'data': "
                               "weights}, got an array");
        }
        const bool want_bytes = cv->metric() == mpr::match::Metric::kHamming;
        const bool is_bytes = a.dtype().is(py::dtype::of<uint8_t>());
        if (want_bytes != is_bytes) {
          throw py::type_error("descriptors['" + name + "']: this channel takes " +
                               (want_bytes ? "a uint8 array (" : "a float32 array (") +
                               std::to_string(cv->dimension()) +
                               (want_bytes ? " bytes)" : " values)") + ", got dtype " +
                               std::string(py::str(a.dtype())));
        }
      }
      if (a.dtype().is(py::dtype::of<uint8_t>())) {
        auto u = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(a);
        out.u8.assign(u.data(), u.data() + u.size());
      } else {
        auto f = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
        if (!f) throw py::type_error("descriptors['" + name + "']: not convertible to float32");
        out.f32.assign(f.data(), f.data() + f.size());
      }
    }
    const mpr::map::GnssFix f = FixArg(fix);
    mpr::match::MatchResult r;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mu_);
      r = matcher_->PushDescriptors(d, f);
    }
    return Finish(r);
  }

  void Reset() {
    py::gil_scoped_release release;  // As for a push: the GIL first, then the mutex.
    std::lock_guard<std::mutex> lock(mu_);
    matcher_->Reset();
  }

  std::vector<std::string> Channels() const { return matcher_->channels(); }
  int64_t NumFrames() const { return matcher_->view().num_frames(); }
  int64_t QueriesSinceReset() {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mu_);  // Another thread's push may be counting.
    return matcher_->queries_since_reset();
  }
  double MaxFullWindowConfidence() const { return matcher_->max_full_window_confidence(); }
  py::dict Options() const {
    const auto& o = matcher_->options();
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
    return d;
  }

 private:
  py::object Finish(const mpr::match::MatchResult& r) {
    if (r.status == mpr::match::MatchStatus::kError) Raise(r.error);
    return JsonToPy(mpr::match::MatchResultToJson(r));
  }

  std::unique_ptr<mpr::match::Matcher> matcher_;
  std::mutex mu_;
};

py::array LoadImagePy(const py::object& path, const std::string& modality) {
  const auto m = Unwrap(mpr::match::ParseModality(modality));
  const std::string p = py::str(py::module_::import("os").attr("fspath")(path));
  cv::Mat img = Unwrap(mpr::match::LoadImage(p, m));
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
      .def_readonly("path", &PyMap::path)
      .def_readonly("num_frames", &PyMap::num_frames)
      .def_property_readonly(
          "schema_version",
          [](const PyMap& p) { return py::make_tuple(p.schema_major, p.schema_minor); })
      .def_readonly("image_width", &PyMap::image_width, "Working image width, px")
      .def_readonly("image_height", &PyMap::image_height, "Working image height, px")
      .def_readonly("utm_zone", &PyMap::utm_zone,
                    "UTM zone 1..60 of easting/northing, 0 = no fixes")
      .def_readonly("utm_north", &PyMap::utm_north)
      .def_readonly("frame_ids", &PyMap::frame_ids, "Per frame: its id (list of str)")
      .def_readonly("color_sources", &PyMap::color_sources,
                    "Per frame: the color image's name as stored ('' if dropped)")
      .def_readonly("lat_deg", &PyMap::lat_deg, "float64 (N,), WGS84 degrees, NaN = no fix")
      .def_readonly("lon_deg", &PyMap::lon_deg, "float64 (N,), WGS84 degrees, NaN = no fix")
      .def_readonly("alt_m", &PyMap::alt_m, "float64 (N,), metres, NaN = unknown")
      .def_readonly("accuracy_m", &PyMap::accuracy_m, "float64 (N,), metres, NaN = unknown")
      .def_readonly("easting_m", &PyMap::easting_m, "float64 (N,), UTM in utm_zone, metres")
      .def_readonly("northing_m", &PyMap::northing_m, "float64 (N,), UTM in utm_zone, metres")
      .def_readonly("timestamp_s", &PyMap::timestamp_s, "float64 (N,), seconds, NaN = unknown")
      .def_readonly("segment", &PyMap::segment, "int32 (N,), segment index of each frame")
      .def_readonly("segments", &PyMap::segments,
                    "list of dicts: name, first_frame, frame_count, source")
      .def_readonly("channels", &PyMap::channels,
                    "dict name -> rows (one per frame): float32 (N, D) for L2 channels (decoded "
                    "for q8/q4 channels), uint8 "
                    "(N, bytes) for Hamming channels; a BoW channel is a CSR dict {'indptr': "
                    "int64 (N+1,), 'indices': uint32 word ids, 'data': float32 weights, "
                    "'shape': (N, words)}: row r is indices/data[indptr[r]:indptr[r+1]]")
      .def_readonly("channel_info", &PyMap::channel_info,
                    "dict name -> {kind, modality, metric, dimension, storage, params}; storage "
                    "is float32, q8, q4 (L2), binary (Hamming) or sparse (BoW)")
      .def_readonly("matcher_params", &PyMap::matcher_params,
                    "dict: weights, n_q, v_min, v_max, threshold, gnss_radius_m")
      .def_readonly(
          "provenance", &PyMap::provenance,
          "list of dicts, one per build, merge or rewrite (maptrim, mapcalibrate, mapindex)")
      .def_readonly("vocabulary_fingerprint", &PyMap::vocabulary_fingerprint)
      .def("__repr__", [](const PyMap& p) {
        return "<mpr.RouteMap '" + p.path + "': " + std::to_string(p.num_frames) + " frames, " +
               std::to_string(py::len(p.channels)) + " channels>";
      });

  m.def("read_map", &ReadMap, py::arg("path"), py::arg("channels") = py::none(),
        py::arg("verify_checksums") = true, py::arg("trusted_keys") = py::none(),
        "Reads a route map file (all channels, or only `channels`: list or comma-separated). "
        "trusted_keys: PEM Ed25519 public key files; if given, a map not signed by one of them "
        "(mapsign) is refused before HDF5 opens it.");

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
      "margin_radius_frames, verify_checksums, trusted_keys "
      "(PEM public key files: only maps signed by one of them are opened).\n"
      "Calls on one Matcher are serialised; use one Matcher per walk.")
      .def(py::init<const std::string&, const py::kwargs&>(), py::arg("path"))
      .def("push", &PyMatcher::Push, py::arg("image"), py::arg("fix") = py::none(),
           py::arg("depth") = py::none(), py::arg("infrared") = py::none(), py::arg("id") = "",
           "Matches one query frame. image: numpy uint8 (H, W, 3) BGR array or image path; "
           "fix: None, (lat_deg, lon_deg[, alt_m[, accuracy_m]]) or a dict with those keys "
           "(lat_deg, lon_deg finite and in range, else ValueError). "
           "Returns the per-query result as a dict (status, best_frame, frame_index, score, "
           "lat_deg, ...: mapmatch's JSON-line fields). Bad input raises mpr.Error and leaves "
           "the walk unchanged.")
      .def("push_descriptors", &PyMatcher::PushDescriptors, py::arg("descriptors"),
           py::arg("fix") = py::none(),
           "Matches precomputed descriptors: dict channel -> float32 (D,) / uint8 (bytes,) row, "
           "or for BoW {'indices': words, 'data': weights}, under canonical channel names "
           "(rows of channels not enabled are ignored; a misspelt name, the wrong dtype or a "
           "non-finite float raise). Returns the result dict.")
      .def("reset", &PyMatcher::Reset, "Starts a new walk (the next query is index 0).")
      .def_property_readonly("channels", &PyMatcher::Channels)
      .def_property_readonly("num_frames", &PyMatcher::NumFrames)
      .def_property_readonly("queries_since_reset", &PyMatcher::QueriesSinceReset)
      .def_property_readonly("max_full_window_confidence", &PyMatcher::MaxFullWindowConfidence,
                             "Calibrated decision: the highest confidence a full-window ungated "
                             "query can get on this map (nan under the paper's rule)")
      .def_property_readonly("options", &PyMatcher::Options, "The resolved options");
}
