// The "cnn" descriptor kind (algorithm.md section 2): activations of named layers of a
// user-supplied pre-trained network, run with OpenCV DNN, flattened, concatenated, optionally
// subsampled by a stored index list, compared with L2 distance. The paper uses GoogLeNet trained
// on Places365 (Zhou et al., TPAMI 2018), layers inception_3a/3x3_reduce and inception_3a/3x3,
// keeping 8192 values (Suenderhauf et al., "On the performance of ConvNet features for place
// recognition", IROS 2015). No model ships with the project.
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

  /// OK, or an invalid-argument error naming the bad field (file contents are not checked).
  Status Validate() const;
  /// Every field (mean as a 4-element array).
  nlohmann::json ToJson() const;
  /// Missing keys take defaults; unknown keys and wrong types are errors naming the key.
  static Result<CnnOptions> FromJson(const nlohmann::json& json);
};

/// Creates a "cnn" extractor (color modality only, per the facts table): reads the model file(s)
/// once into memory, checks their hashes, loads the network (OpenCV exceptions become a
/// kInvalidArgument/kIoError naming the file), runs one forward pass on a black image to find
/// each layer's output size (an unknown layer is an error naming it) and checks the subsample.
/// dimension() = subsample size, or the full concatenated size. Extract() resizes the CV_8UC3
/// image to the input size, runs the network and fills Descriptor::f32. Thread-safe: concurrent
/// Extract() calls use separate network instances built from the same bytes (a small pool).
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

/// The flattened output size of each of options.layers (or of the final output if empty), found
/// by one forward pass on a black input; for choosing a subsample. Fails like
/// CreateCnnExtractor (the subsample and hashes are checked too).
Result<std::vector<int64_t>> CnnLayerSizes(const CnnOptions& options);

}  // namespace mpr::match
