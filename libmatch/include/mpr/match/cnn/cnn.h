// The "cnn" descriptor kind (algorithm.md section 2): activations of named layers of a
// pre-trained network, run with OpenCV DNN, pooled (global average or GeM per channel) or
// flattened and optionally subsampled by a stored index list, optionally L2-normalised,
// compared with L2 distance. The paper uses GoogLeNet trained on Places365 (Zhou et al.,
// TPAMI 2018), layers inception_3a/3x3_reduce and inception_3a/3x3, keeping 8192 values
// (Suenderhauf et al., "On the performance of ConvNet features for place recognition",
// IROS 2015); that network is not obtainable here.
//
// One network ships inside this library (libmatch/src/cnn/networks/README.md): the
// convolutional trunk of Google's ImageNet-trained MobileNetV1 (width 0.5, Apache-2.0),
// converted from its quantised release to float32 by networks/onnx_qdq_to_float.py. Its
// options are ShippedCnnOptions(); a channel names it as model_path "builtin:<name>".
//
// Where the network bytes come from when an extractor is created from stored params:
//   1. model_path "builtin:<name>": the bytes compiled into this library.
//   2. Otherwise, if the context carries the map's embedded networks and one has the
//      channel's model_sha256: those bytes, but only if that hash is trusted (a shipped
//      network, or listed in ExtractorContext::trusted_network_sha256); an untrusted embedded
//      network is refused with an error naming the channel and the hash (OpenCV's ONNX and
//      Caffe parsers are not hardened against malicious files).
//   3. Otherwise the file at model_path (its hash must equal model_sha256 when that is set).
// The same holds for a Caffe config (config_sha256).
//
// Lives in the optional library mpr::match_cnn (links OpenCV DNN); the on-device matcher links
// it only when a map has a CNN channel.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/descriptor.h"

namespace mpr::match {

/// Network and input parameters. Stored as the channel's params (ToJson), so the matcher rebuilds
/// the identical extractor.
struct CnnOptions {
  std::string model_path;   ///< Weights: .onnx, or Caffe .caffemodel (then config_path is set).
  std::string config_path;  ///< Caffe .prototxt; empty for ONNX.
  std::vector<std::string> layers;  ///< Layer names whose outputs are used, in order. A name
                                    ///< is looked up as given, then (ONNX) as "onnx_node!<name>"
                                    ///< (OpenCV 4.6 names ONNX layers so). Empty at creation =
                                    ///< the network's unconnected outputs, recorded in params().
  int input_width = 224;  ///< Network input size, px, in [1, 4096]; the image is resized to it.
  int input_height = 224;
  double scale = 1.0;  ///< Multiplier applied after mean subtraction (blobFromImage), > 0.
  cv::Scalar mean = cv::Scalar(104.0, 117.0, 123.0);  ///< Subtracted per channel, in the image's
                                                      ///< channel order after swap_rb.
  bool swap_rb = false;                               ///< Feed RGB instead of the image's BGR.
  std::vector<int64_t> subsample;  ///< Indices into the concatenated flat activations, kept in
                                   ///< this order; empty = all; each in [0, full size).
  std::string model_sha256;   ///< Hex SHA-256 of the model file. Empty at creation = computed and
                              ///< recorded; otherwise the file must match (kMismatch if not).
  std::string config_sha256;  ///< Same for config_path (empty string when there is no config).
  /// Layout of the network's input tensor: "nchw" (OpenCV's blob, Caffe and most ONNX
  /// exports) or "nhwc" (TensorFlow exports such as the shipped MobileNet): the blob is
  /// transposed to (1, H, W, 3) before it is fed.
  std::string input_layout = "nchw";
  /// How each layer's output (1 x C x H x W, or any shape read as C x rest) becomes values:
  /// "flatten" (all values in OpenCV's order, then `subsample` if set: the paper's way),
  /// "average" (per channel mean over H x W: C values) or "gem" (generalised mean
  /// (mean(max(x, 1e-6)^p))^(1/p) per channel, p = gem_p). Pooled layers give C values each
  /// and accept other input sizes than the network was trained at.
  std::string pooling = "flatten";
  double gem_p = 3.0;  ///< GeM exponent, in [1, 16]; used when pooling == "gem".
  /// Pooled layers ("average", "gem"): pool each of a pool_grid x pool_grid partition of the H x W
  /// positions (rows [r H / g, (r + 1) H / g), columns likewise) rather than all of them, giving
  /// C x g x g values per layer (channel-major, then cell row, cell column): a coarse layout
  /// kept, between pooling (1, the default) and flattening. In [1, 16]; a layer with fewer
  /// positions than g along a side uses g = min(H, W) (a 3-D output, C x rest, is pooled as
  /// one cell). Unused by "flatten".
  int pool_grid = 1;
  /// Scale the final vector (after pooling/subsampling, all layers together) to unit L2 norm
  /// (an all-zero vector stays zero). Then L2 distance is a monotone function of cosine.
  bool l2_normalize = false;

  /// OK, or an invalid-argument error naming the bad field (file contents are not checked).
  Status Validate() const;
  /// Every field (mean as a 4-element array).
  nlohmann::json ToJson() const;
  /// Missing keys take defaults; unknown keys and wrong types are errors naming the key.
  static Result<CnnOptions> FromJson(const nlohmann::json& json);
};

/// The options of the shipped network (model_path "builtin:mobilenet_v1_0.5_trunk", its
/// hash, RGB, NHWC, (x - 128) / 128, and the layer, input size and pooling chosen in
/// docs/descriptors.md). mapbuild uses them for cnn/color when no model is given.
CnnOptions ShippedCnnOptions();

/// A network compiled into this library.
struct ShippedNetwork {
  std::string name;                      ///< As in "builtin:<name>".
  std::string sha256;                    ///< Hex SHA-256 of `bytes`.
  const unsigned char* bytes = nullptr;  ///< Static storage, never freed.
  size_t size = 0;
};
/// Every shipped network (their hashes are trusted without being listed). Thread-safe.
const std::vector<ShippedNetwork>& ShippedNetworks();

/// True if `sha256` (hex) is a shipped network's hash or in `trusted`.
bool IsTrustedNetwork(const std::string& sha256, const std::vector<std::string>& trusted);

/// Parses one --trust-network argument: a 64-digit hex SHA-256 (returned lowercased), or
/// otherwise the path of a file whose SHA-256 is returned. Error names the argument.
Result<std::string> ParseTrustedNetwork(const std::string& file_or_sha256);

/// The network file(s) a CNN channel's params refer to, as they should travel in a map: the
/// model (and Caffe config) bytes with their hashes and base names. Shipped ("builtin:")
/// networks are not returned (every build has them). Reads the files; error names the file.
Result<std::vector<map::EmbeddedNetwork>> NetworkFilesToEmbed(const nlohmann::json& params);

/// Creates a "cnn" extractor (color modality only, per the facts table): takes the network
/// bytes as the file comment says (shipped, embedded in the map and trusted, or read from the
/// file), checks their hashes, loads the network (OpenCV exceptions become a kInvalidArgument
/// naming the file), runs one forward pass on a black image to find each layer's output size
/// (an unknown layer is an error naming it) and checks the subsample. dimension() = number of
/// pooled channels, subsample size, or the full concatenated size. Extract() resizes the
/// CV_8UC3 BGR image to the input size, runs the network and fills Descriptor::f32.
/// Thread-safe: concurrent Extract() calls use separate network instances built from the same
/// bytes (a small pool).
Result<std::unique_ptr<Extractor>> CreateCnnExtractor(const ChannelName& channel,
                                                      const nlohmann::json& params,
                                                      const ExtractorContext& context);

/// Registers CreateCnnExtractor as kind "cnn" with RegisterExtractorKind (descriptor.h).
/// Idempotent and thread-safe. Call it before CreateExtractor("cnn/color", ...).
void RegisterCnnExtractor();

/// `count` distinct indices drawn uniformly from [0, full_size) with a seeded splitmix64 stream
/// (the same list on every platform), sorted increasingly: a stored subsample for CnnOptions
/// (the paper keeps 8192). Error if count < 1 or count > full_size.
Result<std::vector<int64_t>> RandomSubsample(int64_t full_size, int64_t count, uint64_t seed);

/// `base` with the keys of `overrides` (a JSON object of the keys CnnOptions::ToJson writes)
/// put over it, as the tools' --cnn-options does. Two more keys ask for a random subsample
/// rather than listing it: "subsample_count": N (1 <= N <= the layers' size) keeps N values
/// of the layers' output, drawn by RandomSubsample(size, N, "subsample_seed", default 0), the
/// size found as CnnLayerSizes finds it (one forward pass); the stored options then hold the
/// drawn indices, so the channel rebuilds identically. Errors name the key; a list
/// "subsample" together with "subsample_count" is an error.
Result<CnnOptions> ApplyCnnOverrides(const CnnOptions& base, const nlohmann::json& overrides);

/// The flattened output size of each of options.layers (or of the final output if empty), found
/// by one forward pass on a black input; for choosing a subsample. Fails like
/// CreateCnnExtractor (the subsample and hashes are checked too).
Result<std::vector<int64_t>> CnnLayerSizes(const CnnOptions& options);

}  // namespace mpr::match
