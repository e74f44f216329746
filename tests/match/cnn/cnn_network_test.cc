// The shipped network (libmatch/src/cnn/networks/): it is the converter's output, the
// conversion preserves the quantised original (checked against onnx_reference.py, a numpy
// evaluation of the original QDQ graph), and the classifier is real (a real photo lands in
// its ImageNet class).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <tuple>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/test_support.h"
#include "mpr/map/core/file_util.h"
#include "mpr/match/cnn/cnn.h"

namespace mpr::match {
namespace {

const char kNetworks[] = "libmatch/src/cnn/networks/";
const char kConv13[] = "MobilenetV1/MobilenetV1/Conv2d_13_pointwise/Relu6";

// Runs a command; false (a failure in CI, a skip elsewhere) if it fails.
bool Run(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  if (rc == 0) return true;
  const std::string why = cmd + " exited with " + std::to_string(rc) +
                          " (is python3-onnx installed for /usr/bin/python3?)";
  if (mpr::test::InCi()) FAIL(why);
  WARN(why << " - skipping");
  return false;
}

std::string Script(const char* name) {
  return mpr::test::SourcePath(std::string(kNetworks) + name);
}

// The photo as the network's 8-bit RGB input of `size` x `size` (as the extractor makes it:
// cv::resize INTER_LINEAR, then BGR -> RGB), written raw (H x W x 3) to `path`.
cv::Mat PhotoBgr() {
  cv::Mat img = cv::imread(mpr::test::SourcePath("tests/data/photos/grace_hopper.jpg"));
  REQUIRE(!img.empty());
  return img;
}
void WriteRgb(const cv::Mat& bgr, int w, int h, const std::string& path) {
  cv::Mat r, rgb;
  cv::resize(bgr, r, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
  cv::cvtColor(r, rgb, cv::COLOR_BGR2RGB);
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(rgb.data),
             static_cast<std::streamsize>(rgb.total() * 3));
}
std::vector<float> ReadFloats(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  const auto n = static_cast<size_t>(in.tellg()) / sizeof(float);
  std::vector<float> v(n);
  in.seekg(0);
  in.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(n * sizeof(float)));
  return v;
}

// The reference: onnx_reference.py on the original quantised graph, for the 8-bit RGB input.
bool Reference(const std::string& tensor, int w, int h, const mpr::test::TempDir& dir,
               std::vector<float>* out) {
  const std::string in = dir.File("in.raw"), res = dir.File("ref.raw");
  WriteRgb(PhotoBgr(), w, h, in);
  if (!Run("/usr/bin/python3 '" + Script("onnx_reference.py") + "' '" +
           Script("mobilenet_v1_0.5_128_quant.onnx") + "' '" + in + "' 1," + std::to_string(h) +
           "," + std::to_string(w) + ",3 uint8 '" + tensor + "' '" + res + "' > /dev/null")) {
    return false;
  }
  *out = ReadFloats(res);
  return true;
}

nlohmann::json Options(const std::string& model, const std::vector<std::string>& layers, int w,
                       int h) {
  CnnOptions o = ShippedCnnOptions();
  o.model_path = model;
  o.model_sha256.clear();
  o.layers = layers;
  o.input_width = w;
  o.input_height = h;
  o.pooling = "flatten";
  o.l2_normalize = false;
  return o.ToJson();
}

std::vector<float> Extract(const nlohmann::json& params) {
  RegisterCnnExtractor();
  const cv::Mat img = PhotoBgr();
  ExtractorContext ctx;
  ctx.image_width = img.cols;
  ctx.image_height = img.rows;
  auto ex = CreateExtractor("cnn/color", params, ctx);
  INFO(ex.status().ToString());
  REQUIRE(ex.ok());
  Descriptor d;
  const Status s = (*ex)->Extract(img, &d);
  INFO(s.ToString());
  REQUIRE(s.ok());
  return d.f32;
}

TEST_CASE("shipped network: compiled-in bytes are the committed file, the converter's output",
          "[cnn][network]") {
  const auto& shipped = ShippedNetworks();
  REQUIRE(shipped.size() == 1);
  CHECK(shipped[0].name == "mobilenet_v1_0.5_trunk");
  auto file = map::ReadFileToString(
      mpr::test::SourcePath(std::string(kNetworks) + "mobilenet_v1_0.5_trunk.onnx"));
  REQUIRE(file.ok());
  CHECK(shipped[0].size == file->size());
  CHECK(shipped[0].sha256 == map::Sha256Hex(file->data(), file->size()));
  CHECK(IsTrustedNetwork(shipped[0].sha256, {}));
  CHECK_FALSE(IsTrustedNetwork(std::string(64, 'a'), {}));
  CHECK(IsTrustedNetwork(std::string(64, 'a'), {std::string(64, 'a')}));

  // Converting the committed original again gives the committed bytes.
  mpr::test::TempDir dir;
  const std::string out = dir.File("trunk.onnx");
  if (!Run("/usr/bin/python3 '" + Script("onnx_qdq_to_float.py") + "' '" +
           Script("mobilenet_v1_0.5_128_quant.onnx") + "' '" + out + "' --cut " +
           "MobilenetV1/MobilenetV1/Conv2d_13_pointwise/Relu6_dequant > /dev/null")) {
    return;
  }
  auto again = map::ReadFileToString(out);
  REQUIRE(again.ok());
  CHECK(map::Sha256Hex(again->data(), again->size()) == shipped[0].sha256);
}

TEST_CASE("shipped network: OpenCV's float run agrees with the quantised original",
          "[cnn][network]") {
  // At the trained size (128 x 128) and at the shipped size, the flattened Conv2d_13 output.
  for (const auto& [w, h] : {std::pair<int, int>{128, 128}, {288, 160}}) {
    mpr::test::TempDir dir;
    std::vector<float> ref;
    if (!Reference(std::string(kConv13) + "_dequant", w, h, dir, &ref)) return;
    const std::vector<float> got =
        Extract(Options("builtin:mobilenet_v1_0.5_trunk", {kConv13}, w, h));
    REQUIRE(got.size() == ref.size());
    REQUIRE(got.size() == static_cast<size_t>(512 * ((h + 31) / 32) * ((w + 31) / 32)));
    // The original rounds every activation to a grid of 6/255 (0.0235); the float graph does
    // not, so single values drift by up to some tens of grid steps over 27 layers (measured:
    // max 0.83 at 128x128, 0.97 at 288x160), while the vectors agree (measured cosine 0.9977
    // and 0.9975, relative L2 error 0.069 and 0.071).
    double dot = 0, nr = 0, ng = 0, diff2 = 0, max_abs = 0;
    for (size_t i = 0; i < got.size(); ++i) {
      dot += double(got[i]) * ref[i];
      nr += double(ref[i]) * ref[i];
      ng += double(got[i]) * got[i];
      diff2 += (double(got[i]) - ref[i]) * (double(got[i]) - ref[i]);
      max_abs = std::max(max_abs, std::abs(double(got[i]) - ref[i]));
    }
    const double cosine = dot / std::sqrt(nr * ng);
    const double rel = std::sqrt(diff2 / nr);
    INFO(w << "x" << h << ": cosine " << cosine << ", relative L2 error " << rel << ", max |diff| "
           << max_abs);
    CHECK(cosine > 0.99);
    CHECK(rel < 0.12);
    CHECK(max_abs < 1.5);
  }
}

TEST_CASE("converted classifier puts a real photo in its ImageNet class", "[cnn][network]") {
  mpr::test::TempDir dir;
  const std::string full = dir.File("full.onnx");
  if (!Run("/usr/bin/python3 '" + Script("onnx_qdq_to_float.py") + "' '" +
           Script("mobilenet_v1_0.5_128_quant.onnx") + "' '" + full + "' > /dev/null")) {
    return;
  }
  std::vector<float> ref;
  if (!Reference("MobilenetV1/Predictions/Reshape_1_prequant", 128, 128, dir, &ref)) return;
  const std::vector<float> got = Extract(Options(full, {}, 128, 128));
  REQUIRE(got.size() == 1001);
  REQUIRE(ref.size() == 1001);
  std::vector<std::string> labels;
  std::ifstream in(mpr::test::SourcePath(std::string(kNetworks) + "labels_imagenet.txt"));
  for (std::string line; std::getline(in, line);) labels.push_back(line);
  REQUIRE(labels.size() == 1001);
  const auto top = [](const std::vector<float>& p) {
    return static_cast<size_t>(std::max_element(p.begin(), p.end()) - p.begin());
  };
  INFO("OpenCV top-1 " << labels[top(got)] << " " << got[top(got)] << ", reference "
                       << labels[top(ref)] << " " << ref[top(ref)]);
  CHECK(labels[top(got)] == "military uniform");
  CHECK(top(got) == top(ref));
  CHECK(got[top(got)] > 0.2);
  double sum = 0, max_diff = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    sum += got[i];
    max_diff = std::max(max_diff, std::abs(double(got[i]) - ref[i]));
  }
  CHECK(sum == Approx(1.0).margin(1e-3));
  CHECK(max_diff < 0.05);
}

TEST_CASE("shipped options: pooling, L2 normalisation, layout round-trip and are checked",
          "[cnn][network]") {
  const CnnOptions shipped = ShippedCnnOptions();
  auto back = CnnOptions::FromJson(shipped.ToJson());
  REQUIRE(back.ok());
  CHECK(back->ToJson() == shipped.ToJson());
  // pool_grid is written only when not 1: the params of maps built before it are unchanged,
  // and read back as 1.
  nlohmann::json old_params = shipped.ToJson();
  old_params.erase("pool_grid");
  auto old = CnnOptions::FromJson(old_params);
  REQUIRE(old.ok());
  CHECK(old->pool_grid == 1);
  CHECK(!old->ToJson().contains("pool_grid"));
  CHECK(shipped.ToJson().at("pool_grid") == 2);
  CHECK(back->input_layout == "nhwc");
  CHECK(back->pooling == "gem");
  CHECK(back->l2_normalize);

  // GeM over each 2 x 2 cell of Conv2d_11's 10 x 18 positions of 256 channels at 288 x 160,
  // unit length; average and GeM pooling without normalisation are the channel means /
  // generalised means of the flattened output, over all positions or over a grid's cells.
  CHECK(shipped.pool_grid == 2);
  const std::vector<float> gem = Extract(shipped.ToJson());
  REQUIRE(gem.size() == 256 * 4);
  double n2 = 0;
  for (float v : gem) n2 += double(v) * v;
  CHECK(n2 == Approx(1.0).epsilon(1e-5));
  nlohmann::json flat = shipped.ToJson();
  flat["pooling"] = "flatten";
  flat["l2_normalize"] = false;
  flat.erase("pool_grid");
  const std::vector<float> all = Extract(flat);
  constexpr size_t kCells = 10 * 18;
  REQUIRE(all.size() == 256 * kCells);
  nlohmann::json avg = flat;
  avg["pooling"] = "average";
  const std::vector<float> mean = Extract(avg);
  REQUIRE(mean.size() == 256);
  nlohmann::json gem_raw = flat;
  gem_raw["pooling"] = "gem";
  const std::vector<float> g = Extract(gem_raw);
  REQUIRE(g.size() == 256);
  for (size_t c = 0; c < 256; c += 17) {
    double m = 0, m3 = 0;
    for (size_t i = 0; i < kCells; ++i) {
      m += all[c * kCells + i];
      m3 += std::pow(std::max(double(all[c * kCells + i]), 1e-6), 3.0);
    }
    CHECK(mean[c] == Approx(m / kCells).margin(1e-5));
    CHECK(g[c] == Approx(std::cbrt(m3 / kCells)).epsilon(1e-4));
  }
  // Grids: cell (r, k) of a g x g grid holds rows [r 10 / g, (r + 1) 10 / g) and columns
  // [k 18 / g, (k + 1) 18 / g); values channel-major, then cell row, cell column.
  for (int grid : {2, 3}) {
    nlohmann::json cells = gem_raw;
    cells["pool_grid"] = grid;
    const std::vector<float> gg = Extract(cells);
    nlohmann::json cells_avg = avg;
    cells_avg["pool_grid"] = grid;
    const std::vector<float> ga = Extract(cells_avg);
    const size_t per = static_cast<size_t>(grid * grid);
    REQUIRE(gg.size() == 256 * per);
    REQUIRE(ga.size() == 256 * per);
    for (size_t c = 0; c < 256; c += 37) {
      for (int r = 0; r < grid; ++r) {
        for (int k = 0; k < grid; ++k) {
          double m = 0, m3 = 0;
          int n = 0;
          for (int y = r * 10 / grid; y < (r + 1) * 10 / grid; ++y) {
            for (int x = k * 18 / grid; x < (k + 1) * 18 / grid; ++x, ++n) {
              const double v = all[c * kCells + static_cast<size_t>(y * 18 + x)];
              m += v;
              m3 += std::pow(std::max(v, 1e-6), 3.0);
            }
          }
          const size_t at = c * per + static_cast<size_t>(r * grid + k);
          CHECK(ga[at] == Approx(m / n).margin(1e-5));
          CHECK(gg[at] == Approx(std::cbrt(m3 / n)).epsilon(1e-4));
        }
      }
    }
  }

  for (const auto& [key, value, text] :
       {std::tuple<const char*, nlohmann::json, const char*>{"pooling", "max", "pooling = 'max'"},
        {"input_layout", "hwc", "input_layout = 'hwc'"},
        {"gem_p", 0.5, "gem_p = 0.5"},
        {"pool_grid", 17, "pool_grid = 17"},
        {"l2_normalize", "yes", "cnn.l2_normalize must be true or false"}}) {
    nlohmann::json bad = shipped.ToJson();
    bad[key] = value;
    auto r = CnnOptions::FromJson(bad);
    REQUIRE_FALSE(r.ok());
    CHECK_THAT(r.status().message(), Catch::Contains(text));
  }
  nlohmann::json unknown = shipped.ToJson();
  unknown["model_path"] = "builtin:nope";
  auto r = CreateExtractor("cnn/color", unknown, ExtractorContext());
  REQUIRE_FALSE(r.ok());
  CHECK_THAT(r.status().message(), Catch::Contains("cnn/color") &&
                                       Catch::Contains("builtin:nope") &&
                                       Catch::Contains("mobilenet_v1_0.5_trunk"));
}

}  // namespace
}  // namespace mpr::match
