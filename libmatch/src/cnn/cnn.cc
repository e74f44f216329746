#include "mpr/match/cnn/cnn.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <mutex>
#include <set>
#include <utility>

#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

#include "mpr/map/core/file_util.h"
#include "mpr/match/descriptors/json_params.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         std::equal(suffix.rbegin(), suffix.rend(), s.rbegin(), [](char a, char b) {
           return std::tolower(static_cast<unsigned char>(a)) == b;
         });
}

// The model as loaded: file bytes (hashed once, so the network always comes from the bytes
// whose hash was checked) and the OpenCV layer names to read.
struct LoadedModel {
  CnnOptions options;     // With hashes and layers filled in.
  std::string framework;  // "onnx" or "caffe".
  std::vector<uchar> model_bytes;
  std::vector<uchar> config_bytes;
  std::vector<std::string> cv_layers;  // OpenCV names of options.layers.
  std::vector<int64_t> layer_sizes;    // Values per layer after pooling (flattened size).
  int64_t full_size = 0;
};

constexpr char kBuiltinPrefix[] = "builtin:";

bool IsBuiltin(const std::string& path) { return path.rfind(kBuiltinPrefix, 0) == 0; }

std::string BaseName(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

// Pools one layer output (read as C x rest, C = size of dimension 1 for >= 2-D outputs) into
// `flat`, as the options say. Returns the number of values appended.
int64_t PoolInto(const cv::Mat& out, const CnnOptions& o, std::vector<float>* flat) {
  const float* p = out.ptr<float>();
  const int64_t total = static_cast<int64_t>(out.total()) * out.channels();
  if (o.pooling == "flatten" || out.dims < 2) {
    flat->insert(flat->end(), p, p + total);
    return total;
  }
  const int64_t channels = out.size[1];
  const int64_t per = channels > 0 ? total / channels : 0;
  // The positions as H x W (a 3-D output is 1 x rest); cells of a g x g grid over them.
  const int64_t height = out.dims >= 4 ? out.size[2] : 1;
  const int64_t width = height > 0 ? per / height : 0;
  // A 3-D output has height 1, so its grid is 1 x 1 too.
  const int64_t g = std::max<int64_t>(1, std::min<int64_t>(o.pool_grid, std::min(height, width)));
  const bool average = o.pooling == "average";
  for (int64_t c = 0; c < channels; ++c) {
    const float* q = p + c * per;
    for (int64_t r = 0; r < g; ++r) {
      const int64_t y0 = r * height / g, y1 = (r + 1) * height / g;
      for (int64_t k = 0; k < g; ++k) {
        const int64_t x0 = k * width / g, x1 = (k + 1) * width / g;
        double acc = 0.0;
        for (int64_t y = y0; y < y1; ++y) {
          for (int64_t x = x0; x < x1; ++x) {
            const double v = q[y * width + x];
            acc += average ? v : std::pow(std::max<double>(v, 1e-6), o.gem_p);
          }
        }
        const int64_t n = (y1 - y0) * (x1 - x0);
        const double mean = n > 0 ? acc / static_cast<double>(n) : 0.0;
        flat->push_back(static_cast<float>(average ? mean : std::pow(mean, 1.0 / o.gem_p)));
      }
    }
  }
  return channels * g * g;
}

// The network input for a CV_8UC3 BGR image: blobFromImage's NCHW blob, or for "nhwc" the same
// values (resize, optional R/B swap, minus mean, times scale) as a 1 x H x W x 3 tensor.
cv::Mat MakeInput(const cv::Mat& image, const CnnOptions& o) {
  const cv::Size size(o.input_width, o.input_height);
  if (o.input_layout != "nhwc") {
    return cv::dnn::blobFromImage(image, o.scale, size, o.mean, o.swap_rb, /*crop=*/false, CV_32F);
  }
  cv::Mat resized;
  cv::resize(image, resized, size, 0, 0, cv::INTER_LINEAR);
  if (o.swap_rb) cv::cvtColor(resized, resized, cv::COLOR_BGR2RGB);
  cv::Mat f;
  resized.convertTo(f, CV_32F);
  f -= cv::Scalar(o.mean[0], o.mean[1], o.mean[2]);
  f *= o.scale;
  const int dims[4] = {1, o.input_height, o.input_width, 3};
  return cv::Mat(4, dims, CV_32F, f.data).clone();
}

Result<cv::dnn::Net> MakeNet(const LoadedModel& m) {
  try {
    // (cv::dnn::readNet(framework, buffers) of OpenCV 4.6 does not know "onnx".)
    cv::dnn::Net net = m.framework == "onnx"
                           ? cv::dnn::readNetFromONNX(m.model_bytes)
                           : cv::dnn::readNetFromCaffe(m.config_bytes, m.model_bytes);
    if (net.empty()) {
      return Status::InvalidArgument("OpenCV DNN could not load the model " + m.options.model_path);
    }
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    return net;
  } catch (const std::exception& e) {
    return Status::InvalidArgument(
        "OpenCV DNN could not load the model " + m.options.model_path +
        (m.options.config_path.empty() ? std::string() : " with config " + m.options.config_path) +
        ": " + e.what());
  }
}

// Runs the network on a CV_8UC3 image and returns the flattened outputs of every layer.
// `sizes` (optional) receives the flattened size of each layer's output.
Status Forward(cv::dnn::Net& net, const LoadedModel& m, const cv::Mat& image,
               std::vector<float>* flat, std::vector<int64_t>* sizes = nullptr) {
  const CnnOptions& o = m.options;
  try {
    net.setInput(MakeInput(image, o));
    std::vector<cv::Mat> outs;
    net.forward(outs, m.cv_layers);
    if (outs.size() != m.cv_layers.size()) {
      return Status::Internal("OpenCV DNN returned " + std::to_string(outs.size()) +
                              " outputs for " + std::to_string(m.cv_layers.size()) + " layers");
    }
    flat->clear();
    for (size_t i = 0; i < outs.size(); ++i) {
      cv::Mat out = outs[i];
      if (out.depth() != CV_32F) out.convertTo(out, CV_32F);
      if (!out.isContinuous()) out = out.clone();
      const int64_t total = PoolInto(out, o, flat);
      if (!m.layer_sizes.empty() && total != m.layer_sizes[i]) {
        return Status::Internal("layer '" + o.layers[i] + "' gave " + std::to_string(total) +
                                " values, " + std::to_string(m.layer_sizes[i]) + " at creation");
      }
      if (sizes != nullptr) sizes->push_back(total);
    }
    return Status::Ok();
  } catch (const std::exception& e) {
    return Status::InvalidArgument("OpenCV DNN forward pass of " + o.model_path +
                                   " failed: " + e.what());
  }
}

// The bytes of a model or config (see cnn.h for the order: shipped, embedded and trusted,
// file) and their hash. `expected` is the stored hash ("" = none yet).
Result<std::string> FetchBytes(const std::string& path, const std::string& expected,
                               const char* role, const ExtractorContext& context,
                               std::vector<uchar>* out) {
  if (IsBuiltin(path)) {
    const std::string name = path.substr(sizeof(kBuiltinPrefix) - 1);
    std::string known;
    for (const ShippedNetwork& n : ShippedNetworks()) {
      if (n.name == name) {
        out->assign(n.bytes, n.bytes + n.size);
        return n.sha256;
      }
      known += (known.empty() ? "" : ", ") + n.name;
    }
    return Status::NotFound(std::string("CNN ") + role + " " + path +
                            ": this build ships no such network (ships: " + known + ")");
  }
  if (!expected.empty() && context.networks != nullptr) {
    for (const map::EmbeddedNetwork& e : *context.networks) {
      if (e.sha256 != expected) continue;
      if (!IsTrustedNetwork(e.sha256, context.trusted_network_sha256)) {
        return Status::Mismatch(
            std::string("the map carries the CNN ") + role + " '" + e.file_name +
            "' with SHA-256 " + e.sha256 +
            ", which is not on this device's allow-list of trusted networks (OpenCV's model "
            "parsers are not hardened against malicious files); if you trust it, pass "
            "--trust-network " +
            e.sha256 + " (or the file)");
      }
      const std::string hash = map::Sha256Hex(e.bytes.data(), e.bytes.size());
      if (hash != e.sha256) {
        return Status::Corrupt(std::string("the map's embedded CNN ") + role + " " + e.sha256 +
                               " has SHA-256 " + hash);
      }
      out->assign(e.bytes.begin(), e.bytes.end());
      return hash;
    }
  }
  auto contents = map::ReadFileToString(path);
  if (!contents.ok()) return contents.status().WithContext(std::string("CNN ") + role);
  out->assign(contents->begin(), contents->end());
  return map::Sha256Hex(contents->data(), contents->size());
}

// Fetches, hashes and loads the model, resolves the layers and measures their outputs.
Result<LoadedModel> Load(const CnnOptions& options, const ExtractorContext& context) {
  MPR_RETURN_IF_ERROR(options.Validate());
  LoadedModel m;
  m.options = options;
  CnnOptions& o = m.options;
  if (IsBuiltin(o.model_path)) {
    m.framework = "onnx";
    if (!o.config_path.empty()) {
      return Status::InvalidArgument("CNN option config_path must be empty for the shipped " +
                                     o.model_path + " (" + o.config_path + ")");
    }
  } else if (EndsWith(o.model_path, ".onnx")) {
    m.framework = "onnx";
    if (!o.config_path.empty()) {
      return Status::InvalidArgument("CNN option config_path must be empty for an ONNX model (" +
                                     o.config_path + ")");
    }
  } else if (EndsWith(o.model_path, ".caffemodel")) {
    m.framework = "caffe";
    if (o.config_path.empty()) {
      return Status::InvalidArgument("CNN option config_path: the Caffe model " + o.model_path +
                                     " needs its .prototxt");
    }
  } else {
    return Status::InvalidArgument("CNN option model_path: " + o.model_path +
                                   " is neither .onnx nor .caffemodel");
  }
  MPR_ASSIGN_OR_RETURN(const std::string model_hash,
                       FetchBytes(o.model_path, o.model_sha256, "model", context, &m.model_bytes));
  if (!o.model_sha256.empty() && o.model_sha256 != model_hash) {
    return Status::Mismatch("CNN model " + o.model_path + " has SHA-256 " + model_hash +
                            " but the channel was made with " + o.model_sha256);
  }
  o.model_sha256 = model_hash;
  if (!o.config_path.empty()) {
    MPR_ASSIGN_OR_RETURN(
        const std::string config_hash,
        FetchBytes(o.config_path, o.config_sha256, "config", context, &m.config_bytes));
    if (!o.config_sha256.empty() && o.config_sha256 != config_hash) {
      return Status::Mismatch("CNN config " + o.config_path + " has SHA-256 " + config_hash +
                              " but the channel was made with " + o.config_sha256);
    }
    o.config_sha256 = config_hash;
  } else if (!o.config_sha256.empty()) {
    return Status::InvalidArgument("CNN option config_sha256 is set but config_path is empty");
  }

  MPR_ASSIGN_OR_RETURN(cv::dnn::Net net, MakeNet(m));
  try {
    if (o.layers.empty()) {
      o.layers = net.getUnconnectedOutLayersNames();
      if (o.layers.empty())
        return Status::InvalidArgument("CNN model " + o.model_path + " has no output layer");
    }
    for (const std::string& name : o.layers) {
      if (net.getLayerId(name) >= 0) {
        m.cv_layers.push_back(name);
      } else if (net.getLayerId("onnx_node!" + name) >= 0) {
        m.cv_layers.push_back("onnx_node!" + name);
      } else {
        std::string known;
        for (const std::string& l : net.getLayerNames()) {
          if (known.size() > 400) {
            known += ", ...";
            break;
          }
          known += (known.empty() ? "" : ", ") + l;
        }
        return Status::InvalidArgument("CNN model " + o.model_path + " has no layer '" + name +
                                       "' (layers: " + known + ")");
      }
    }
  } catch (const std::exception& e) {
    return Status::InvalidArgument("CNN model " + o.model_path + ": " + e.what());
  }
  std::vector<float> flat;
  const cv::Mat black(o.input_height, o.input_width, CV_8UC3, cv::Scalar::all(0));
  std::vector<int64_t> sizes;
  MPR_RETURN_IF_ERROR(Forward(net, m, black, &flat, &sizes));
  m.layer_sizes = std::move(sizes);
  for (int64_t s : m.layer_sizes) m.full_size += s;
  if (m.full_size != static_cast<int64_t>(flat.size()) || m.full_size == 0) {
    return Status::Internal("CNN model " + o.model_path + ": inconsistent output sizes");
  }
  std::vector<int64_t> sorted = o.subsample;
  std::sort(sorted.begin(), sorted.end());
  for (size_t i = 0; i < sorted.size(); ++i) {
    if (sorted[i] >= m.full_size) {
      return Status::InvalidArgument("CNN option subsample has index " + std::to_string(sorted[i]) +
                                     " but the layers give only " + std::to_string(m.full_size) +
                                     " values");
    }
    if (i > 0 && sorted[i] == sorted[i - 1]) {
      return Status::InvalidArgument("CNN option subsample repeats index " +
                                     std::to_string(sorted[i]));
    }
  }
  return m;
}

class CnnExtractor final : public Extractor {
 public:
  CnnExtractor(std::string channel, const KindFacts* facts, Modality modality, LoadedModel model,
               cv::dnn::Net first, int width, int height)
      : channel_(std::move(channel)),
        facts_(facts),
        modality_(modality),
        model_(std::move(model)),
        width_(width),
        height_(height) {
    pool_.push_back(std::make_unique<cv::dnn::Net>(std::move(first)));
  }

  const std::string& channel() const override { return channel_; }
  const KindFacts& facts() const override { return *facts_; }
  Modality modality() const override { return modality_; }
  int64_t dimension() const override {
    return model_.options.subsample.empty() ? model_.full_size
                                            : static_cast<int64_t>(model_.options.subsample.size());
  }
  nlohmann::json params() const override { return model_.options.ToJson(); }

  Status Extract(const cv::Mat& image, Descriptor* out) const override {
    if (out == nullptr) return Status::InvalidArgument(channel_ + ": null output descriptor");
    MPR_RETURN_IF_ERROR(CheckExtractorInput(channel_, image, modality_, width_, height_));
    // Take a network instance (forward() mutates it), or build one from the checked bytes.
    std::unique_ptr<cv::dnn::Net> net;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!pool_.empty()) {
        net = std::move(pool_.back());
        pool_.pop_back();
      }
    }
    if (!net) {
      auto made = MakeNet(model_);
      if (!made.ok()) return made.status().WithContext(channel_);
      net = std::make_unique<cv::dnn::Net>(std::move(*made));
    }
    std::vector<float> flat;
    const Status s = Forward(*net, model_, image, &flat);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      pool_.push_back(std::move(net));
    }
    MPR_RETURN_IF_ERROR(s.WithContext(channel_));
    out->u8.clear();
    out->bow.clear();
    const std::vector<int64_t>& sub = model_.options.subsample;
    if (sub.empty()) {
      out->f32 = std::move(flat);
    } else {
      out->f32.resize(sub.size());
      for (size_t i = 0; i < sub.size(); ++i) out->f32[i] = flat[sub[i]];
    }
    double norm2 = 0.0;
    for (float v : out->f32) {
      if (!std::isfinite(v)) {
        return Status::InvalidArgument(channel_ + ": the network produced a non-finite value");
      }
      norm2 += static_cast<double>(v) * v;
    }
    if (model_.options.l2_normalize && norm2 > 0.0) {
      const float inv = static_cast<float>(1.0 / std::sqrt(norm2));
      for (float& v : out->f32) v *= inv;
    }
    return Status::Ok();
  }

 private:
  std::string channel_;
  const KindFacts* facts_;
  Modality modality_;
  LoadedModel model_;
  int width_, height_;
  mutable std::mutex mutex_;
  mutable std::vector<std::unique_ptr<cv::dnn::Net>> pool_;
};

}  // namespace

Status CnnOptions::Validate() const {
  auto bad = [](const std::string& m) { return Status::InvalidArgument("CNN option " + m); };
  if (model_path.empty()) return bad("model_path is empty");
  for (size_t i = 0; i < layers.size(); ++i) {
    if (layers[i].empty()) return bad("layers[" + std::to_string(i) + "] is empty");
  }
  if (input_width < 1 || input_width > 4096) {
    return bad("input_width = " + std::to_string(input_width) + " is outside [1, 4096]");
  }
  if (input_height < 1 || input_height > 4096) {
    return bad("input_height = " + std::to_string(input_height) + " is outside [1, 4096]");
  }
  if (!std::isfinite(scale) || !(scale > 0))
    return bad("scale = " + std::to_string(scale) + " <= 0");
  for (int c = 0; c < 4; ++c) {
    if (!std::isfinite(mean[c])) return bad("mean[" + std::to_string(c) + "] is not finite");
  }
  if (input_layout != "nchw" && input_layout != "nhwc") {
    return bad("input_layout = '" + input_layout + "' is neither 'nchw' nor 'nhwc'");
  }
  if (pooling != "flatten" && pooling != "average" && pooling != "gem") {
    return bad("pooling = '" + pooling + "' is not 'flatten', 'average' or 'gem'");
  }
  if (!std::isfinite(gem_p) || gem_p < 1.0 || gem_p > 16.0) {
    return bad("gem_p = " + std::to_string(gem_p) + " is outside [1, 16]");
  }
  if (pool_grid < 1 || pool_grid > 16) {
    return bad("pool_grid = " + std::to_string(pool_grid) + " is outside [1, 16]");
  }
  for (size_t i = 0; i < subsample.size(); ++i) {
    if (subsample[i] < 0) {
      return bad("subsample[" + std::to_string(i) + "] = " + std::to_string(subsample[i]) + " < 0");
    }
  }
  return Status::Ok();
}

nlohmann::json CnnOptions::ToJson() const {
  nlohmann::json j = {{"model_path", model_path},
                      {"config_path", config_path},
                      {"layers", layers},
                      {"input_width", input_width},
                      {"input_height", input_height},
                      {"scale", scale},
                      {"mean", {mean[0], mean[1], mean[2], mean[3]}},
                      {"swap_rb", swap_rb},
                      {"subsample", subsample},
                      {"model_sha256", model_sha256},
                      {"config_sha256", config_sha256},
                      {"input_layout", input_layout},
                      {"pooling", pooling},
                      {"gem_p", gem_p},
                      {"l2_normalize", l2_normalize}};
  // Written only when not the default, so that the params of maps built before it existed (and
  // their digests) are unchanged.
  if (pool_grid != 1) j["pool_grid"] = pool_grid;
  return j;
}

Result<CnnOptions> CnnOptions::FromJson(const nlohmann::json& json) {
  CnnOptions o;
  const ParamReader r(json, "cnn");
  MPR_RETURN_IF_ERROR(r.CheckObject());
  MPR_RETURN_IF_ERROR(
      r.CheckKeys({"model_path", "config_path", "layers", "input_width", "input_height", "scale",
                   "mean", "swap_rb", "subsample", "model_sha256", "config_sha256", "input_layout",
                   "pooling", "gem_p", "l2_normalize", "pool_grid"}));
  MPR_RETURN_IF_ERROR(r.Read("model_path", &o.model_path));
  MPR_RETURN_IF_ERROR(r.Read("config_path", &o.config_path));
  MPR_RETURN_IF_ERROR(r.Read("layers", &o.layers));
  MPR_RETURN_IF_ERROR(r.Read("input_width", &o.input_width));
  MPR_RETURN_IF_ERROR(r.Read("input_height", &o.input_height));
  MPR_RETURN_IF_ERROR(r.Read("scale", &o.scale));
  MPR_RETURN_IF_ERROR(r.Read("swap_rb", &o.swap_rb));
  MPR_RETURN_IF_ERROR(r.Read("subsample", &o.subsample));
  MPR_RETURN_IF_ERROR(r.Read("model_sha256", &o.model_sha256));
  MPR_RETURN_IF_ERROR(r.Read("config_sha256", &o.config_sha256));
  MPR_RETURN_IF_ERROR(r.Read("input_layout", &o.input_layout));
  MPR_RETURN_IF_ERROR(r.Read("pooling", &o.pooling));
  MPR_RETURN_IF_ERROR(r.Read("gem_p", &o.gem_p));
  MPR_RETURN_IF_ERROR(r.Read("pool_grid", &o.pool_grid));
  MPR_RETURN_IF_ERROR(r.Read("l2_normalize", &o.l2_normalize));
  if (r.Has("mean")) {
    std::vector<double> m;
    MPR_RETURN_IF_ERROR(r.Read("mean", &m));
    if (m.empty() || m.size() > 4) {
      return r.Error("mean", "must have 1 to 4 values, got " + json.at("mean").dump());
    }
    o.mean = cv::Scalar(0, 0, 0, 0);
    for (size_t c = 0; c < m.size(); ++c) o.mean[static_cast<int>(c)] = m[c];
  }
  MPR_RETURN_IF_ERROR(o.Validate());
  return o;
}

Result<std::unique_ptr<Extractor>> CreateCnnExtractor(const ChannelName& channel,
                                                      const nlohmann::json& params,
                                                      const ExtractorContext& context) {
  MPR_ASSIGN_OR_RETURN(const KindFacts* facts, FindKind("cnn"));
  if (channel.kind != "cnn") return Status::InvalidArgument("not a CNN channel");
  if (!facts->Accepts(channel.modality)) {
    return Status::InvalidArgument(std::string("the CNN kind does not accept modality ") +
                                   ModalityName(channel.modality));
  }
  if (context.image_width < 1 || context.image_height < 1) {
    return Status::InvalidArgument("bad working image size");
  }
  MPR_ASSIGN_OR_RETURN(CnnOptions options,
                       CnnOptions::FromJson(params.is_null() ? nlohmann::json::object() : params));
  MPR_ASSIGN_OR_RETURN(LoadedModel model, Load(options, context));
  MPR_ASSIGN_OR_RETURN(cv::dnn::Net net, MakeNet(model));
  return std::unique_ptr<Extractor>(
      std::make_unique<CnnExtractor>(channel.ToString(), facts, channel.modality, std::move(model),
                                     std::move(net), context.image_width, context.image_height));
}

void RegisterCnnExtractor() {
  static std::once_flag once;
  std::call_once(once, [] { RegisterExtractorKind("cnn", CreateCnnExtractor); });
}

Result<std::vector<int64_t>> RandomSubsample(int64_t full_size, int64_t count, uint64_t seed) {
  if (count < 1 || count > full_size) {
    return Status::InvalidArgument("subsample of " + std::to_string(count) + " values from " +
                                   std::to_string(full_size) + " is impossible");
  }
  // splitmix64 stream and a partial Fisher-Yates shuffle over a lazily materialised identity.
  uint64_t state = seed;
  auto next = [&state] {
    uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  auto below = [&next](uint64_t n) {
    const uint64_t max = std::numeric_limits<uint64_t>::max();
    const uint64_t limit = max - max % n;
    uint64_t r;
    do r = next();
    while (r >= limit);
    return r % n;
  };
  std::vector<int64_t> perm(full_size);
  for (int64_t i = 0; i < full_size; ++i) perm[i] = i;
  for (int64_t i = 0; i < count; ++i) {
    const int64_t j = i + static_cast<int64_t>(below(static_cast<uint64_t>(full_size - i)));
    std::swap(perm[i], perm[j]);
  }
  perm.resize(count);
  std::sort(perm.begin(), perm.end());
  return perm;
}

Result<std::vector<int64_t>> CnnLayerSizes(const CnnOptions& options) {
  MPR_ASSIGN_OR_RETURN(LoadedModel model, Load(options, ExtractorContext()));
  return model.layer_sizes;
}

Result<CnnOptions> ApplyCnnOverrides(const CnnOptions& base, const nlohmann::json& overrides) {
  if (!overrides.is_object()) {
    return Status::InvalidArgument("CNN options: not a JSON object: " + overrides.dump());
  }
  const ParamReader reader(overrides, "CNN options");
  int64_t count = 0;
  MPR_RETURN_IF_ERROR(reader.Read("subsample_count", &count));
  if (reader.Has("subsample_count") && count < 1) {
    return Status::InvalidArgument("CNN option subsample_count = " + std::to_string(count) +
                                   " is not >= 1");
  }
  uint64_t seed = 0;  // Any 64-bit seed (ParamReader reads signed integers only).
  if (reader.Has("subsample_seed")) {
    const nlohmann::json& v = overrides.at("subsample_seed");
    if (!v.is_number_unsigned() && !(v.is_number_integer() && v.get<int64_t>() >= 0)) {
      return Status::InvalidArgument("CNN option subsample_seed = " + v.dump() +
                                     " is not an integer >= 0");
    }
    seed = v.get<uint64_t>();
  }
  nlohmann::json j = base.ToJson();
  j.update(overrides);
  j.erase("subsample_count");
  j.erase("subsample_seed");
  if (overrides.contains("subsample_seed") && count == 0) {
    return Status::InvalidArgument("CNN option subsample_seed needs subsample_count");
  }
  if (count > 0 && overrides.contains("subsample")) {
    return Status::InvalidArgument("CNN options subsample and subsample_count exclude each other");
  }
  if (count > 0) j["subsample"] = nlohmann::json::array();
  MPR_ASSIGN_OR_RETURN(CnnOptions o, CnnOptions::FromJson(j));
  if (count == 0) return o;
  MPR_ASSIGN_OR_RETURN(std::vector<int64_t> sizes, CnnLayerSizes(o));
  int64_t full = 0;
  for (int64_t v : sizes) full += v;
  auto sub = RandomSubsample(full, count, seed);
  if (!sub.ok()) return sub.status().WithContext("CNN option subsample_count");
  o.subsample = std::move(sub).value();
  return o;
}

CnnOptions ShippedCnnOptions() {
  CnnOptions o;
  const ShippedNetwork& n = ShippedNetworks().front();
  o.model_path = kBuiltinPrefix + n.name;
  o.model_sha256 = n.sha256;
  // The layer, input size and pooling measured best across three datasets
  // (docs/descriptors.md): Conv2d_11 (256 channels, stride 16), GeM p = 3, at 288 x 160, pooled
  // over each cell of a 2 x 2 grid of its 10 x 18 positions (1024 values; chosen on Gardens
  // Point and Corridor, the walking sets, Nordland held out).
  o.layers = {"MobilenetV1/MobilenetV1/Conv2d_11_pointwise/Relu6"};
  o.input_width = 288;
  o.input_height = 160;
  o.input_layout = "nhwc";
  o.swap_rb = true;                               // The network was trained on RGB.
  o.mean = cv::Scalar(128.0, 128.0, 128.0, 0.0);  // (x - 128) / 128, the quantised input's map.
  o.scale = 1.0 / 128.0;
  o.pooling = "gem";
  o.gem_p = 3.0;
  o.pool_grid = 2;
  o.l2_normalize = true;
  return o;
}

bool IsTrustedNetwork(const std::string& sha256, const std::vector<std::string>& trusted) {
  for (const ShippedNetwork& n : ShippedNetworks()) {
    if (n.sha256 == sha256) return true;
  }
  return std::find(trusted.begin(), trusted.end(), sha256) != trusted.end();
}

Result<std::string> ParseTrustedNetwork(const std::string& file_or_sha256) {
  const bool hex = file_or_sha256.size() == 64 &&
                   std::all_of(file_or_sha256.begin(), file_or_sha256.end(),
                               [](unsigned char c) { return std::isxdigit(c) != 0; });
  if (hex) {
    std::string lower = file_or_sha256;
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return lower;
  }
  auto contents = map::ReadFileToString(file_or_sha256);
  if (!contents.ok()) {
    return contents.status().WithContext("--trust-network '" + file_or_sha256 +
                                         "' is neither a 64-digit SHA-256 nor a file");
  }
  return map::Sha256Hex(contents->data(), contents->size());
}

Result<std::vector<map::EmbeddedNetwork>> NetworkFilesToEmbed(const nlohmann::json& params) {
  MPR_ASSIGN_OR_RETURN(CnnOptions o,
                       CnnOptions::FromJson(params.is_null() ? nlohmann::json::object() : params));
  std::vector<map::EmbeddedNetwork> files;
  const std::pair<const std::string*, const std::string*> roles[] = {
      {&o.model_path, &o.model_sha256}, {&o.config_path, &o.config_sha256}};
  for (const auto& [path, expected] : roles) {
    if (path->empty() || IsBuiltin(*path)) continue;
    auto contents = map::ReadFileToString(*path);
    if (!contents.ok()) return contents.status().WithContext("CNN network to embed in the map");
    map::EmbeddedNetwork e;
    e.sha256 = map::Sha256Hex(contents->data(), contents->size());
    if (!expected->empty() && *expected != e.sha256) {
      return Status::Mismatch("CNN network " + *path + " has SHA-256 " + e.sha256 +
                              " but the channel was made with " + *expected +
                              " (did the file change during the build?)");
    }
    e.file_name = BaseName(*path);
    e.bytes.assign(contents->begin(), contents->end());
    files.push_back(std::move(e));
  }
  return files;
}

}  // namespace mpr::match
