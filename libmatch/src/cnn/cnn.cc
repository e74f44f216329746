#include "mpr/match/cnn/cnn.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <mutex>
#include <set>
#include <utility>

#include <opencv2/dnn.hpp>

#include "mpr/map/core/file_util.h"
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
  std::vector<int64_t> layer_sizes;    // Flattened output size per layer.
  int64_t full_size = 0;
};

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
    cv::Mat blob = cv::dnn::blobFromImage(image, o.scale, cv::Size(o.input_width, o.input_height),
                                          o.mean, o.swap_rb, /*crop=*/false, CV_32F);
    net.setInput(blob);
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
      const int64_t total = static_cast<int64_t>(out.total()) * out.channels();
      if (!m.layer_sizes.empty() && total != m.layer_sizes[i]) {
        return Status::Internal("layer '" + o.layers[i] + "' gave " + std::to_string(total) +
                                " values, " + std::to_string(m.layer_sizes[i]) + " at creation");
      }
      if (sizes != nullptr) sizes->push_back(total);
      const float* p = out.ptr<float>();
      flat->insert(flat->end(), p, p + total);
    }
    return Status::Ok();
  } catch (const std::exception& e) {
    return Status::InvalidArgument("OpenCV DNN forward pass of " + o.model_path +
                                   " failed: " + e.what());
  }
}

Result<std::string> ReadBytes(const std::string& path, const char* role, std::vector<uchar>* out) {
  auto contents = map::ReadFileToString(path);
  if (!contents.ok()) return contents.status().WithContext(std::string("CNN ") + role);
  out->assign(contents->begin(), contents->end());
  return map::Sha256Hex(contents->data(), contents->size());
}

// Reads, hashes and loads the model, resolves the layers and measures their outputs.
Result<LoadedModel> Load(const CnnOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  LoadedModel m;
  m.options = options;
  CnnOptions& o = m.options;
  if (EndsWith(o.model_path, ".onnx")) {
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
                       ReadBytes(o.model_path, "model", &m.model_bytes));
  if (!o.model_sha256.empty() && o.model_sha256 != model_hash) {
    return Status::Mismatch("CNN model " + o.model_path + " has SHA-256 " + model_hash +
                            " but the channel was made with " + o.model_sha256);
  }
  o.model_sha256 = model_hash;
  if (!o.config_path.empty()) {
    MPR_ASSIGN_OR_RETURN(const std::string config_hash,
                         ReadBytes(o.config_path, "config", &m.config_bytes));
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
    MPR_RETURN_IF_ERROR(CheckModalityImage(image, modality_).WithContext(channel_));
    if (image.cols != width_ || image.rows != height_) {
      return Status::InvalidArgument(channel_ + ": image is " + std::to_string(image.cols) + "x" +
                                     std::to_string(image.rows) +
                                     ", the extractor's working size is " + std::to_string(width_) +
                                     "x" + std::to_string(height_) + " (preprocess first)");
    }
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
    for (float v : out->f32) {
      if (!std::isfinite(v)) {
        return Status::InvalidArgument(channel_ + ": the network produced a non-finite value");
      }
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

template <typename T>
Status Get(const nlohmann::json& j, const char* key, T* out) {
  const auto it = j.find(key);
  if (it == j.end()) return Status::Ok();
  try {
    *out = it->get<T>();
  } catch (const nlohmann::json::exception&) {
    return Status::InvalidArgument(std::string("CNN option '") + key + "' has the wrong type (" +
                                   it->dump() + ")");
  }
  return Status::Ok();
}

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
  for (size_t i = 0; i < subsample.size(); ++i) {
    if (subsample[i] < 0) {
      return bad("subsample[" + std::to_string(i) + "] = " + std::to_string(subsample[i]) + " < 0");
    }
  }
  return Status::Ok();
}

nlohmann::json CnnOptions::ToJson() const {
  return {{"model_path", model_path},
          {"config_path", config_path},
          {"layers", layers},
          {"input_width", input_width},
          {"input_height", input_height},
          {"scale", scale},
          {"mean", {mean[0], mean[1], mean[2], mean[3]}},
          {"swap_rb", swap_rb},
          {"subsample", subsample},
          {"model_sha256", model_sha256},
          {"config_sha256", config_sha256}};
}

Result<CnnOptions> CnnOptions::FromJson(const nlohmann::json& json) {
  if (!json.is_object()) {
    return Status::InvalidArgument("CNN options must be a JSON object, got " + json.dump());
  }
  static const std::set<std::string> kKeys = {
      "model_path", "config_path", "layers",    "input_width",  "input_height", "scale",
      "mean",       "swap_rb",     "subsample", "model_sha256", "config_sha256"};
  for (auto it = json.begin(); it != json.end(); ++it) {
    if (!kKeys.count(it.key()))
      return Status::InvalidArgument("unknown CNN option '" + it.key() + "'");
  }
  CnnOptions o;
  MPR_RETURN_IF_ERROR(Get(json, "model_path", &o.model_path));
  MPR_RETURN_IF_ERROR(Get(json, "config_path", &o.config_path));
  MPR_RETURN_IF_ERROR(Get(json, "layers", &o.layers));
  MPR_RETURN_IF_ERROR(Get(json, "input_width", &o.input_width));
  MPR_RETURN_IF_ERROR(Get(json, "input_height", &o.input_height));
  MPR_RETURN_IF_ERROR(Get(json, "scale", &o.scale));
  MPR_RETURN_IF_ERROR(Get(json, "swap_rb", &o.swap_rb));
  MPR_RETURN_IF_ERROR(Get(json, "subsample", &o.subsample));
  MPR_RETURN_IF_ERROR(Get(json, "model_sha256", &o.model_sha256));
  MPR_RETURN_IF_ERROR(Get(json, "config_sha256", &o.config_sha256));
  if (const auto it = json.find("mean"); it != json.end()) {
    std::vector<double> m;
    MPR_RETURN_IF_ERROR(Get(json, "mean", &m));
    if (m.empty() || m.size() > 4) {
      return Status::InvalidArgument("CNN option 'mean' must have 1 to 4 values, got " +
                                     it->dump());
    }
    o.mean = cv::Scalar(0, 0, 0, 0);
    for (size_t c = 0; c < m.size(); ++c) o.mean[static_cast<int>(c)] = m[c];
  }
  if (const auto it = json.find("subsample"); it != json.end()) {
    for (size_t i = 0; i < it->size(); ++i) {
      if (!(*it)[i].is_number_integer()) {
        return Status::InvalidArgument("CNN option 'subsample' element " + std::to_string(i) +
                                       " is not an integer: " + (*it)[i].dump());
      }
    }
  }
  for (const char* key : {"input_width", "input_height"}) {
    if (json.contains(key) && !json[key].is_number_integer()) {
      return Status::InvalidArgument(std::string("CNN option '") + key + "' must be an integer");
    }
  }
  MPR_RETURN_IF_ERROR(o.Validate());
  return o;
}

Result<std::unique_ptr<Extractor>> CreateCnnExtractor(const ChannelName& channel,
                                                      const nlohmann::json& params,
                                                      const ExtractorContext& context) {
  MPR_ASSIGN_OR_RETURN(const KindFacts* facts, FindKind("cnn"));
  if (channel.kind != "cnn") return Status::InvalidArgument("not a CNN channel");
  const bool accepted = (channel.modality == Modality::kColor && facts->accepts_color) ||
                        (channel.modality == Modality::kDepth && facts->accepts_depth) ||
                        (channel.modality == Modality::kInfrared && facts->accepts_infrared);
  if (!accepted) {
    return Status::InvalidArgument(std::string("the CNN kind does not accept modality ") +
                                   ModalityName(channel.modality));
  }
  if (context.image_width < 1 || context.image_height < 1) {
    return Status::InvalidArgument("bad working image size");
  }
  MPR_ASSIGN_OR_RETURN(CnnOptions options,
                       CnnOptions::FromJson(params.is_null() ? nlohmann::json::object() : params));
  MPR_ASSIGN_OR_RETURN(LoadedModel model, Load(options));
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
  MPR_ASSIGN_OR_RETURN(LoadedModel model, Load(options));
  return model.layer_sizes;
}

}  // namespace mpr::match
