#include "mpr/match/cnn/cnn.h"

#include <cstdlib>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/test_support.h"
#include "mpr/map/core/file_util.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

// Writes the tiny ONNX network of tests/match/cnn/make_tiny_cnn.py (weights fixed by `seed`).
// Returns false (after a warning; a failure in CI) when python3-onnx is missing.
bool MakeTinyCnn(const std::string& path, int seed) {
  const std::string cmd = "/usr/bin/python3 '" +
                          mpr::test::SourcePath("tests/match/cnn/make_tiny_cnn.py") + "' '" + path +
                          "' " + std::to_string(seed);
  const int rc = std::system(cmd.c_str());
  if (rc != 0) {
    const std::string why = "could not generate the test ONNX model (" + cmd + " exited with " +
                            std::to_string(rc) + "; is python3-onnx installed?)";
    if (mpr::test::InCi()) FAIL(why);
    WARN(why << " - skipping");
    return false;
  }
  return true;
}

// The tiny network written to a temporary folder, with the CNN extractor registered.
struct TinyModel {
  explicit TinyModel(int seed) {
    RegisterCnnExtractor();
    made = MakeTinyCnn(path, seed);
  }
  mpr::test::TempDir dir;
  std::string path = dir.File("tiny.onnx");
  bool made = false;
};

// The cnn/color extractor for `params`; the test stops when it cannot be made.
std::unique_ptr<Extractor> RequireCnn(const nlohmann::json& params) {
  Result<std::unique_ptr<Extractor>> ex = CreateExtractor("cnn/color", params, ExtractorContext());
  INFO(ex.status().ToString());
  REQUIRE(ex.ok());
  return std::move(ex).value();
}

cv::Mat RandomImage(uint64_t seed) {
  cv::Mat img(240, 320, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(img, cv::RNG::UNIFORM, 0, 256);
  return img;
}

nlohmann::json TinyParams(const std::string& model) {
  return {{"model_path", model}, {"layers", {"relu1", "pool"}}, {"input_width", 64},
          {"input_height", 48},  {"scale", 1.0 / 255.0},        {"mean", {0.0, 0.0, 0.0}}};
}

constexpr int64_t kRelu1Size = 4 * 24 * 32;
constexpr int64_t kPoolSize = 8;

TEST_CASE("CNN extractor: layers flattened and concatenated, deterministic", "[cnn]") {
  const TinyModel tiny(1);
  if (!tiny.made) return;
  const std::string& model = tiny.path;

  const std::unique_ptr<Extractor> ex = RequireCnn(TinyParams(model));
  CHECK(ex->channel() == "cnn/color");
  CHECK(std::string(ex->facts().kind) == "cnn");
  CHECK(ex->dimension() == kRelu1Size + kPoolSize);
  const nlohmann::json params = ex->params();
  auto hash = map::Sha256File(model);
  INFO(hash.status().ToString());
  REQUIRE(hash.ok());
  CHECK(params["model_sha256"] == *hash);
  CHECK(params["layers"] == nlohmann::json({"relu1", "pool"}));
  CHECK(params["input_width"] == 64);

  const cv::Mat img = RandomImage(3);
  Descriptor a, b, c;
  REQUIRE(ex->Extract(img, &a).ok());
  REQUIRE(ex->Extract(img, &b).ok());
  REQUIRE(a.f32.size() == static_cast<size_t>(kRelu1Size + kPoolSize));
  CHECK(a.f32 == b.f32);
  for (float v : a.f32) CHECK(v >= 0.0f);  // Both layers follow a ReLU.

  // Rebuilt from its params: identical output.
  const std::unique_ptr<Extractor> rebuilt = RequireCnn(params);
  CHECK(rebuilt->params() == params);
  REQUIRE(rebuilt->Extract(img, &c).ok());
  CHECK(a.f32 == c.f32);

  // Another image gives another descriptor.
  Descriptor d;
  REQUIRE(ex->Extract(RandomImage(4), &d).ok());
  CHECK(d.f32 != a.f32);

  // Concurrent extraction (separate network instances) gives the same values.
  std::vector<Descriptor> outs(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] { REQUIRE(ex->Extract(img, &outs[t]).ok()); });
  }
  for (auto& t : threads) t.join();
  for (const Descriptor& o : outs) CHECK(o.f32 == a.f32);
}

TEST_CASE("CNN layer outputs are laid out as OpenCV computes them", "[cnn]") {
  const TinyModel tiny(2);
  if (!tiny.made) return;
  const std::string& model = tiny.path;
  nlohmann::json p = TinyParams(model);
  p["layers"] = {"relu2", "pool"};
  const std::unique_ptr<Extractor> ex = RequireCnn(p);
  REQUIRE(ex->dimension() == 8 * 12 * 16 + 8);
  Descriptor d;
  REQUIRE(ex->Extract(RandomImage(9), &d).ok());
  // pool[c] is the mean of relu2's channel c (NCHW flattening, layers in the given order).
  for (int ch = 0; ch < 8; ++ch) {
    double mean = 0;
    for (int i = 0; i < 12 * 16; ++i) mean += d.f32[ch * 12 * 16 + i];
    mean /= 12 * 16;
    CHECK(d.f32[8 * 12 * 16 + ch] == Approx(mean).margin(1e-5));
  }
  auto sizes = CnnLayerSizes(*CnnOptions::FromJson(p));
  INFO(sizes.status().ToString());
  REQUIRE(sizes.ok());
  CHECK(*sizes == std::vector<int64_t>{8 * 12 * 16, 8});

  // No layers given: the network's output ("pool") is used and recorded.
  p.erase("layers");
  const std::unique_ptr<Extractor> out_only = RequireCnn(p);
  CHECK(out_only->dimension() == kPoolSize);
  CHECK(out_only->params()["layers"] == nlohmann::json({"pool"}));
}

TEST_CASE("CNN subsample by a stored index list", "[cnn]") {
  const TinyModel tiny(1);
  if (!tiny.made) return;
  const std::string& model = tiny.path;
  const std::unique_ptr<Extractor> full = RequireCnn(TinyParams(model));
  auto sub = RandomSubsample(kRelu1Size + kPoolSize, 100, 7);
  INFO(sub.status().ToString());
  REQUIRE(sub.ok());
  REQUIRE(sub->size() == 100);
  CHECK(std::is_sorted(sub->begin(), sub->end()));
  CHECK(std::adjacent_find(sub->begin(), sub->end()) == sub->end());
  CHECK(*RandomSubsample(kRelu1Size + kPoolSize, 100, 7) == *sub);
  CHECK(*RandomSubsample(kRelu1Size + kPoolSize, 100, 8) != *sub);
  CHECK(!RandomSubsample(10, 11, 0).ok());

  nlohmann::json p = TinyParams(model);
  p["subsample"] = *sub;
  const std::unique_ptr<Extractor> ex = RequireCnn(p);
  CHECK(ex->dimension() == 100);
  CHECK(ex->params()["subsample"] == nlohmann::json(*sub));
  const cv::Mat img = RandomImage(5);
  Descriptor f, s;
  REQUIRE(full->Extract(img, &f).ok());
  REQUIRE(ex->Extract(img, &s).ok());
  REQUIRE(s.f32.size() == 100);
  for (size_t i = 0; i < sub->size(); ++i) CHECK(s.f32[i] == f.f32[(*sub)[i]]);

  p["subsample"] = {0, kRelu1Size + kPoolSize};
  auto out_of_range = CreateExtractor("cnn/color", p, ExtractorContext());
  REQUIRE(!out_of_range.ok());
  CHECK_THAT(out_of_range.status().message(), Catch::Contains("subsample"));
  p["subsample"] = {3, 3};
  CHECK(!CreateExtractor("cnn/color", p, ExtractorContext()).ok());
  p["subsample"] = {-1};
  CHECK(!CreateExtractor("cnn/color", p, ExtractorContext()).ok());
  p["subsample"] = {1, 2.5};
  auto fractional = CreateExtractor("cnn/color", p, ExtractorContext());
  REQUIRE(!fractional.ok());
  CHECK_THAT(fractional.status().message(), Catch::Contains("element 1"));
}

TEST_CASE("CNN grid pooling averages each cell, and a layer with fewer positions keeps one cell",
          "[cnn]") {
  const TinyModel tiny(2);
  if (!tiny.made) return;
  const std::unique_ptr<Extractor> full = RequireCnn(TinyParams(tiny.path));  // Flattened.
  nlohmann::json p = TinyParams(tiny.path);
  p["pooling"] = "average";
  p["pool_grid"] = 2;
  const std::unique_ptr<Extractor> grid = RequireCnn(p);
  // relu1 (4 x 24 x 32) gives 4 channels x 2 x 2 cells; pool (8 x 1 x 1) is smaller than the
  // grid, which is clamped to 1 x 1 there: its 8 values pass through.
  REQUIRE(grid->dimension() == 4 * 4 + kPoolSize);
  const cv::Mat img = RandomImage(9);
  Descriptor f, g;
  REQUIRE(full->Extract(img, &f).ok());
  REQUIRE(grid->Extract(img, &g).ok());
  for (int c = 0; c < 4; ++c) {
    for (int r = 0; r < 2; ++r) {
      for (int k = 0; k < 2; ++k) {
        double sum = 0.0;
        for (int y = r * 12; y < (r + 1) * 12; ++y)
          for (int x = k * 16; x < (k + 1) * 16; ++x) sum += f.f32[c * 24 * 32 + y * 32 + x];
        INFO("channel " << c << " cell " << r << "," << k);
        CHECK(g.f32[c * 4 + r * 2 + k] == Approx(sum / (12 * 16)).epsilon(1e-5));
      }
    }
  }
  for (int64_t i = 0; i < kPoolSize; ++i) {
    CHECK(g.f32[16 + i] == Approx(f.f32[kRelu1Size + i]).epsilon(1e-6));
  }
}

TEST_CASE("ApplyCnnOverrides: keys over a base, and a drawn subsample by count and seed", "[cnn]") {
  const TinyModel tiny(1);
  if (!tiny.made) return;
  auto base = CnnOptions::FromJson(TinyParams(tiny.path));
  REQUIRE(base.ok());
  // Plain keys go over the base.
  auto plain = ApplyCnnOverrides(*base, {{"pooling", "average"}, {"l2_normalize", true}});
  REQUIRE(plain.ok());
  CHECK(plain->pooling == "average");
  CHECK(plain->l2_normalize);
  CHECK(plain->model_path == base->model_path);
  // subsample_count draws RandomSubsample over the layers' whole size; the indices are stored.
  auto drawn = ApplyCnnOverrides(*base, {{"subsample_count", 100}, {"subsample_seed", 7}});
  INFO(drawn.status().ToString());
  REQUIRE(drawn.ok());
  CHECK(drawn->subsample == *RandomSubsample(kRelu1Size + kPoolSize, 100, 7));
  CHECK(ApplyCnnOverrides(*base, {{"subsample_count", 100}})->subsample ==
        *RandomSubsample(kRelu1Size + kPoolSize, 100, 0));
  const std::unique_ptr<Extractor> ex = RequireCnn(drawn->ToJson());
  CHECK(ex->dimension() == 100);
  CHECK(ex->params()["subsample"] == nlohmann::json(drawn->subsample));
  // Over pooled layers the count is of the pooled values.
  auto pooled = ApplyCnnOverrides(*base, {{"pooling", "average"}, {"subsample_count", 5}});
  REQUIRE(pooled.ok());
  CHECK(pooled->subsample == *RandomSubsample(4 + 8, 5, 0));
  // Errors name the key.
  for (const nlohmann::json& bad :
       {nlohmann::json{{"subsample_count", 0}}, nlohmann::json{{"subsample_count", 2.5}},
        nlohmann::json{{"subsample_seed", 3}},
        nlohmann::json{{"subsample_count", 5}, {"subsample_seed", -1}},
        nlohmann::json{{"subsample_count", 5}, {"subsample", {1, 2}}},
        nlohmann::json{{"subsample_count", kRelu1Size + kPoolSize + 1}}}) {
    INFO(bad.dump());
    auto r = ApplyCnnOverrides(*base, bad);
    REQUIRE(!r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains("subsample"));
  }
  CHECK(!ApplyCnnOverrides(*base, nlohmann::json::array()).ok());
}

TEST_CASE("CNN refuses a model whose hash differs and reports load errors as values", "[cnn]") {
  const TinyModel tiny(1);
  if (!tiny.made) return;
  const std::string& model = tiny.path;
  const std::unique_ptr<Extractor> ex = RequireCnn(TinyParams(model));
  const nlohmann::json params = ex->params();

  SECTION("model replaced by another one") {
    REQUIRE(MakeTinyCnn(model, 2));  // Other weights, same path.
    auto refused = CreateExtractor("cnn/color", params, ExtractorContext());
    REQUIRE(!refused.ok());
    CHECK(refused.status().code() == map::StatusCode::kMismatch);
    CHECK_THAT(refused.status().message(), Catch::Contains(model));
    CHECK_THAT(refused.status().message(),
               Catch::Contains(params["model_sha256"].get<std::string>()));
  }
  SECTION("unknown layer names the layer") {
    nlohmann::json p = TinyParams(model);
    p["layers"] = {"relu1", "inception_3a/3x3"};
    auto r = CreateExtractor("cnn/color", p, ExtractorContext());
    REQUIRE(!r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains("inception_3a/3x3"));
  }
  SECTION("a corrupt or missing model file is an error, not an exception") {
    const std::string junk = tiny.dir.File("junk.onnx");
    { std::ofstream(junk) << "this is not a protobuf"; }
    nlohmann::json p = TinyParams(junk);
    auto r = CreateExtractor("cnn/color", p, ExtractorContext());
    REQUIRE(!r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains(junk));
    p = TinyParams(tiny.dir.File("missing.onnx"));
    r = CreateExtractor("cnn/color", p, ExtractorContext());
    REQUIRE(!r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains("missing.onnx"));
    p = TinyParams(tiny.dir.File("model.pb"));
    r = CreateExtractor("cnn/color", p, ExtractorContext());
    REQUIRE(!r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains(".onnx"));
    p = TinyParams(tiny.dir.File("model.caffemodel"));
    r = CreateExtractor("cnn/color", p, ExtractorContext());
    REQUIRE(!r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains("prototxt"));
  }
  SECTION("bad params and images") {
    nlohmann::json p = TinyParams(model);
    p["layer"] = "pool";
    auto r = CreateExtractor("cnn/color", p, ExtractorContext());
    REQUIRE(!r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains("layer"));
    p = TinyParams(model);
    p["input_width"] = 0;
    r = CreateExtractor("cnn/color", p, ExtractorContext());
    REQUIRE(!r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains("input_width"));
    p = TinyParams(model);
    p["scale"] = "big";
    CHECK(!CreateExtractor("cnn/color", p, ExtractorContext()).ok());
    CHECK(!CreateExtractor("cnn/depth", TinyParams(model), ExtractorContext()).ok());
    CHECK(!CreateExtractor("cnn/color", nlohmann::json::object(), ExtractorContext()).ok());

    Descriptor d;
    CHECK(!ex->Extract(cv::Mat(240, 320, CV_8UC1, cv::Scalar(0)), &d).ok());
    CHECK(!ex->Extract(cv::Mat(120, 160, CV_8UC3, cv::Scalar(0)), &d).ok());
    CHECK(!ex->Extract(RandomImage(1), nullptr).ok());
  }
}

TEST_CASE("CNN loads a Caffe prototxt + caffemodel pair and checks both hashes", "[cnn]") {
  RegisterCnnExtractor();
  mpr::test::TempDir dir;
  // A weight-free Caffe network (an empty .caffemodel is a valid, empty NetParameter).
  const std::string proto = dir.File("deploy.prototxt");
  const std::string weights = dir.File("tiny.caffemodel");
  {
    std::ofstream(proto)
        << "name: \"tiny\"\n"
           "input: \"data\"\n"
           "input_dim: 1 input_dim: 3 input_dim: 48 input_dim: 64\n"
           "layer { name: \"pool1\" type: \"Pooling\" bottom: \"data\" "
           "top: \"pool1\" pooling_param { pool: MAX kernel_size: 4 stride: 4 } }\n"
           "layer { name: \"neg\" type: \"Power\" bottom: \"pool1\" "
           "top: \"neg\" power_param { scale: -1 } }\n";
    std::ofstream(weights).flush();
  }
  nlohmann::json p = {{"model_path", weights}, {"config_path", proto}, {"layers", {"pool1", "neg"}},
                      {"input_width", 64},     {"input_height", 48},   {"mean", {0.0, 0.0, 0.0}}};
  const std::unique_ptr<Extractor> ex = RequireCnn(p);
  CHECK(ex->dimension() == 2 * 3 * 12 * 16);
  const nlohmann::json params = ex->params();
  CHECK(params["config_sha256"] == *map::Sha256File(proto));
  CHECK(params["model_sha256"] == *map::Sha256File(weights));
  Descriptor d;
  REQUIRE(ex->Extract(RandomImage(2), &d).ok());
  const size_t half = 3 * 12 * 16;
  for (size_t i = 0; i < half; ++i) {
    CHECK(d.f32[i] >= 0.0f);
    CHECK(d.f32[half + i] == -d.f32[i]);  // "neg" = -pool1, in the requested order.
  }
  // Editing the prototxt is caught by its hash.
  { std::ofstream(proto, std::ios::app) << "# edited\n"; }
  auto refused = CreateExtractor("cnn/color", params, ExtractorContext());
  REQUIRE(!refused.ok());
  CHECK(refused.status().code() == map::StatusCode::kMismatch);
  CHECK_THAT(refused.status().message(), Catch::Contains(proto));
}

TEST_CASE("CnnOptions JSON round trip", "[cnn]") {
  CnnOptions o;
  o.model_path = "/models/googlenet_places365.caffemodel";
  o.config_path = "/models/deploy.prototxt";
  o.layers = {"inception_3a/3x3_reduce", "inception_3a/3x3"};
  o.subsample = {1, 5, 9};
  o.swap_rb = true;
  o.model_sha256 = "ab";
  auto back = CnnOptions::FromJson(o.ToJson());
  INFO(back.status().ToString());
  REQUIRE(back.ok());
  CHECK(back->ToJson() == o.ToJson());
  CHECK(back->mean == o.mean);
  CHECK(back->input_width == 224);
  CHECK(CnnOptions().Validate().message().find("model_path") != std::string::npos);
}

TEST_CASE("a foreign ONNX model from libonnx-testdata is loaded or refused, never thrown",
          "[cnn]") {
  RegisterCnnExtractor();
  // Debian's libonnx-testdata: one Conv node on a 1x1x7x5 input, weights as a graph input.
  const std::string path =
      "/usr/share/libonnx-testdata/data/node/test_conv_with_strides_padding/model.onnx";
  if (!std::ifstream(path)) {
    WARN("no " << path << " - skipping");
    return;
  }
  const nlohmann::json p = {{"model_path", path}, {"input_width", 5}, {"input_height", 7}};
  CHECK_NOTHROW(CreateExtractor("cnn/color", p, ExtractorContext()));
}

}  // namespace
}  // namespace mpr::match
