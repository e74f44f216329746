// Descriptor interface: names, facts table, factory, registry, channel header; preprocessing;
// distance kernels against naive references.
#include "mpr/match/descriptors/descriptor.h"

#include <atomic>
#include <cmath>
#include <fstream>
#include <random>
#include <set>
#include <thread>

#include <exiv2/exiv2.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/test_support.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"
#include "mpr/match/descriptors/distance.h"
#include "mpr/match/descriptors/preprocess.h"

namespace mpr::match {
namespace {

TEST_CASE("modality and metric names round-trip, ir is an alias", "[descriptor]") {
  for (Modality m : {Modality::kColor, Modality::kDepth, Modality::kInfrared}) {
    auto parsed = ParseModality(ModalityName(m));
    REQUIRE(parsed.ok());
    CHECK(*parsed == m);
  }
  auto ir = ParseModality("ir");
  REQUIRE(ir.ok());
  CHECK(*ir == Modality::kInfrared);
  auto bad = ParseModality("thermal");
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), Catch::Contains("thermal"));
  for (Metric m : {Metric::kL2, Metric::kHamming, Metric::kBowL1}) {
    auto parsed = ParseMetric(MetricName(m));
    REQUIRE(parsed.ok());
    CHECK(*parsed == m);
  }
  CHECK_FALSE(ParseMetric("cosine").ok());
}

TEST_CASE("channel names parse to canonical form and refuse bad combinations", "[descriptor]") {
  auto c = ParseChannelName("gist/ir");
  REQUIRE(c.ok());
  CHECK(c->kind == "gist");
  CHECK(c->modality == Modality::kInfrared);
  CHECK(c->ToString() == "gist/infrared");
  CHECK(ParseChannelName("ldb/depth")->ToString() == "ldb/depth");

  auto depth_bow = ParseChannelName("bow/depth");
  REQUIRE_FALSE(depth_bow.ok());
  CHECK_THAT(depth_bow.status().message(), Catch::Contains("bow/depth"));
  auto unknown = ParseChannelName("sift/color");
  REQUIRE_FALSE(unknown.ok());
  CHECK_THAT(unknown.status().message(), Catch::Contains("sift"));
  CHECK_FALSE(ParseChannelName("gist").ok());
  CHECK_FALSE(ParseChannelName("gist/color/x").ok());
  CHECK_FALSE(ParseChannelName("cnn/depth").ok());
}

TEST_CASE("facts table and the paper's Table 3 weights", "[descriptor]") {
  const auto& kinds = AllKinds();
  REQUIRE(kinds.size() == 4);
  CHECK(std::string(kinds[0].kind) == "gist");
  CHECK(std::string(kinds[1].kind) == "ldb");
  CHECK(std::string(kinds[2].kind) == "bow");
  CHECK(std::string(kinds[3].kind) == "cnn");
  CHECK((*FindKind("ldb"))->metric == Metric::kHamming);
  CHECK((*FindKind("ldb"))->element_type == map::ElementType::kUint8);
  CHECK((*FindKind("bow"))->higher_is_closer);
  CHECK_FALSE((*FindKind("gist"))->higher_is_closer);
  CHECK_FALSE(FindKind("orb").ok());

  const auto& paper = PaperChannels();
  REQUIRE(paper.size() == 9);
  const std::vector<std::pair<std::string, double>> table3 = {
      {"bow/color", 1.245},  {"bow/infrared", 1.685},  {"gist/color", 1.579},
      {"gist/depth", 1.091}, {"gist/infrared", 0.987}, {"ldb/color", 0.526},
      {"ldb/depth", 0.623},  {"ldb/infrared", 0.840},  {"cnn/color", 1.422}};
  for (size_t i = 0; i < table3.size(); ++i) {
    CHECK(paper[i] == table3[i].first);
    auto parsed = ParseChannelName(paper[i]);
    REQUIRE(parsed.ok());
    CHECK(parsed->ToString() == paper[i]);
    CHECK(PaperWeight(paper[i]) == table3[i].second);
  }
  CHECK(PaperWeight("gist/ir") == 0.987);
  CHECK(PaperWeight("nonsense") == 0.0);
}

TEST_CASE("factory builds gist and ldb with the documented dimensions", "[descriptor]") {
  ExtractorContext ctx;
  struct Expect {
    const char* channel;
    int64_t dim;
    map::ElementType type;
  };
  for (const Expect& e : {Expect{"gist/color", 1152, map::ElementType::kFloat32},
                          Expect{"gist/ir", 384, map::ElementType::kFloat32},
                          Expect{"gist/depth", 384, map::ElementType::kFloat32},
                          Expect{"ldb/color", 522, map::ElementType::kUint8},
                          Expect{"ldb/infrared", 348, map::ElementType::kUint8},
                          Expect{"ldb/depth", 348, map::ElementType::kUint8}}) {
    auto x = CreateExtractor(e.channel, nlohmann::json::object(), ctx);
    REQUIRE(x.ok());
    CHECK((*x)->dimension() == e.dim);
    map::Channel header = MakeChannelHeader(**x);
    CHECK(header.name == (*x)->channel());
    CHECK(header.dimension == e.dim);
    CHECK(header.element_type == e.type);
    CHECK(header.params == (*x)->params());
    CHECK(header.modality == ModalityName((*x)->modality()));
    CHECK(header.kind == std::string((*x)->facts().kind));
    CHECK(header.metric == MetricName((*x)->facts().metric));
    CHECK(header.f32.empty());
    CHECK(header.u8.empty());
  }
  CHECK((*CreateExtractor("gist/ir", nullptr, ctx))->channel() == "gist/infrared");
}

TEST_CASE("factory errors name the channel and the bad key", "[descriptor]") {
  ExtractorContext ctx;
  auto unknown_key = CreateExtractor("gist/color", {{"scales", 3}}, ctx);
  REQUIRE_FALSE(unknown_key.ok());
  CHECK_THAT(unknown_key.status().message(), Catch::Contains("scales"));
  CHECK_THAT(unknown_key.status().message(), Catch::Contains("gist/color"));
  auto bad_value = CreateExtractor("ldb/ir", {{"grids", {2, 40}}}, ctx);
  REQUIRE_FALSE(bad_value.ok());
  CHECK_THAT(bad_value.status().message(), Catch::Contains("grids"));
  auto not_object = CreateExtractor("ldb/ir", nlohmann::json::array({1}), ctx);
  REQUIRE_FALSE(not_object.ok());
  ExtractorContext tiny;
  tiny.image_width = 4;
  CHECK_FALSE(CreateExtractor("gist/color", {}, tiny).ok());
  auto bow = CreateExtractor("bow/color", {}, ctx);  // No vocabulary in the context.
  CHECK_FALSE(bow.ok());
}

// A minimal extractor for the registry test: dimension and params only.
class FakeExtractor : public Extractor {
 public:
  explicit FakeExtractor(const ChannelName& c) : name_(c.ToString()) {}
  const std::string& channel() const override { return name_; }
  const KindFacts& facts() const override { return **FindKind("cnn"); }
  Modality modality() const override { return Modality::kColor; }
  int64_t dimension() const override { return 7; }
  nlohmann::json params() const override { return {{"fake", true}}; }
  Status Extract(const cv::Mat&, Descriptor* out) const override {
    out->f32.assign(7, 1.0f);
    return Status::Ok();
  }

 private:
  std::string name_;
};

TEST_CASE("registry: cnn is created through a registered creator, thread-safely", "[descriptor]") {
  // Before registration in this process the kind is not available; the test binary never
  // links the real CNN module.
  ExtractorContext ctx;
  std::atomic<int> calls{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&calls] {
      for (int i = 0; i < 50; ++i) {
        RegisterExtractorKind(
            "cnn",
            [&calls](const ChannelName& c, const nlohmann::json&,
                     const ExtractorContext&) -> Result<std::unique_ptr<Extractor>> {
              ++calls;
              return std::unique_ptr<Extractor>(new FakeExtractor(c));
            });
        auto x = CreateExtractor("cnn/color", {}, ExtractorContext{});
        if (!x.ok() || (*x)->dimension() != 7) ++calls;  // Would break the count below.
      }
    });
  }
  for (auto& t : threads) t.join();
  CHECK(calls.load() == 200);
  auto x = CreateExtractor("cnn/color", {}, ctx);
  REQUIRE(x.ok());
  CHECK((*x)->params() == nlohmann::json({{"fake", true}}));
}

TEST_CASE("Hamming distance equals a naive bit count on random data", "[distance]") {
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> byte(0, 255);
  for (size_t bytes : {0, 1, 7, 8, 9, 31, 32, 174, 175, 1000}) {
    for (size_t offset : {0, 1, 3}) {  // Unaligned starts.
      std::vector<uint8_t> a(bytes + offset), b(bytes + offset);
      for (auto& v : a) v = static_cast<uint8_t>(byte(rng));
      for (auto& v : b) v = static_cast<uint8_t>(byte(rng));
      int naive = 0;
      for (size_t i = 0; i < bytes; ++i) {
        for (int k = 0; k < 8; ++k)
          naive += ((a[offset + i] >> k) & 1) != ((b[offset + i] >> k) & 1);
      }
      CHECK(HammingDistance(a.data() + offset, b.data() + offset, bytes) == naive);
      CHECK(HammingDistance(a.data() + offset, a.data() + offset, bytes) == 0);
    }
  }
}

TEST_CASE("L2 distance equals a double-precision reference", "[distance]") {
  std::mt19937 rng(7);
  std::normal_distribution<float> normal(0.0f, 10.0f);
  for (size_t n : {0, 1, 5, 8, 13, 384, 1152, 8192}) {
    std::vector<float> a(n), b(n);
    for (auto& v : a) v = normal(rng);
    for (auto& v : b) v = normal(rng);
    double ref = 0.0;
    for (size_t i = 0; i < n; ++i) ref += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    CHECK(SquaredL2Distance(a.data(), b.data(), n) == Approx(ref).epsilon(1e-5).margin(1e-6));
    CHECK(L2Distance(a.data(), b.data(), n) == Approx(std::sqrt(ref)).epsilon(1e-5).margin(1e-6));
    CHECK(L2Distance(a.data(), a.data(), n) == 0.0f);
  }
}

TEST_CASE("asymmetric q8/q4 kernels equal the L2 distance to the decoded row", "[distance]") {
  // Reference: decode the codes (offset + scale * code) and take the double-precision squared L2
  // distance to the float query (map::DecodeRow is the decoder the matcher's Row() uses).
  std::mt19937 rng(11);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  for (map::Quantization q : {map::Quantization::kQ8, map::Quantization::kQ4}) {
    for (size_t n : {size_t{1}, size_t{7}, size_t{8}, size_t{9}, size_t{31}, size_t{1152}}) {
      INFO(map::QuantizationName(q) << " n = " << n);
      map::Channel c;
      c.name = "gist/color";
      c.metric = "l2";
      c.element_type = map::ElementType::kUint8;
      c.quantization = q;
      c.dimension = static_cast<int64_t>(n);
      for (size_t d = 0; d < n; ++d) {
        c.quant_offset.push_back(normal(rng));
        c.quant_scale.push_back(d % 5 == 2 ? 0.0f : 0.02f * (1.0f + std::fabs(normal(rng))));
      }
      const size_t row_bytes = static_cast<size_t>(map::CodeBytes(c.dimension, q));
      c.u8.resize(row_bytes);
      for (size_t k = 0; k < row_bytes; ++k) c.u8[k] = static_cast<uint8_t>(rng());
      if (q == map::Quantization::kQ4 && n % 2 == 1) c.u8.back() &= 0x0F;
      std::vector<float> decoded(n), query(n), r(n);
      map::DecodeRow(c, 0, decoded.data());
      for (size_t d = 0; d < n; ++d) {
        query[d] = decoded[d] + 0.1f * normal(rng);
        r[d] = query[d] - c.quant_offset[d];
      }
      double ref = 0.0;
      for (size_t d = 0; d < n; ++d) {
        const double diff = double(query[d]) - double(decoded[d]);
        ref += diff * diff;
      }
      const float got = q == map::Quantization::kQ8
                            ? SquaredL2DistanceQ8(r.data(), c.quant_scale.data(), c.u8.data(), n)
                            : SquaredL2DistanceQ4(r.data(), c.quant_scale.data(), c.u8.data(), n);
      CHECK(got == Approx(ref).epsilon(1e-4).margin(1e-5));
      // The float kernel on the decoded row agrees too (what a dequantised map would give).
      CHECK(SquaredL2Distance(query.data(), decoded.data(), n) ==
            Approx(got).epsilon(1e-4).margin(1e-5));
    }
  }
}

TEST_CASE("LoadImage gives the documented types and names the file on errors", "[preprocess]") {
  if (!mpr::test::HaveDataset("sevenscenes_stairs_mini/seq-01/frame-000000.depth.png")) return;
  const std::string depth_path =
      mpr::test::DatasetPath("sevenscenes_stairs_mini/seq-01/frame-000000.depth.png");
  const std::string color_path =
      mpr::test::DatasetPath("sevenscenes_stairs_mini/seq-01/frame-000000.color.jpg");
  auto depth = LoadImage(depth_path, Modality::kDepth);
  REQUIRE(depth.ok());
  CHECK(depth->type() == CV_16UC1);
  CHECK(depth->size() == cv::Size(640, 480));
  auto color = LoadImage(color_path, Modality::kColor);
  REQUIRE(color.ok());
  CHECK(color->type() == CV_8UC3);
  auto ir = LoadImage(color_path, Modality::kInfrared);  // Color file as IR -> grey.
  REQUIRE(ir.ok());
  CHECK(ir->type() == CV_8UC1);

  auto missing = LoadImage("/nonexistent/x.png", Modality::kColor);
  REQUIRE_FALSE(missing.ok());
  CHECK_THAT(missing.status().message(), Catch::Contains("/nonexistent/x.png"));
  auto depth_as_color = LoadImage(depth_path, Modality::kColor);
  REQUIRE_FALSE(depth_as_color.ok());
  CHECK_THAT(depth_as_color.status().message(), Catch::Contains(depth_path));
  auto color_as_depth = LoadImage(color_path, Modality::kDepth);
  REQUIRE_FALSE(color_as_depth.ok());
  CHECK_THAT(color_as_depth.status().message(), Catch::Contains(color_path));

  mpr::test::TempDir dir;
  cv::Mat c16(10, 12, CV_16UC3, cv::Scalar(1000, 2000, 3000));
  REQUIRE(cv::imwrite(dir.File("c16.png"), c16));
  auto bad16 = LoadImage(dir.File("c16.png"), Modality::kColor);
  REQUIRE_FALSE(bad16.ok());
  CHECK_THAT(bad16.status().message(), Catch::Contains("c16.png"));
  CHECK_THAT(bad16.status().message(), Catch::Contains("8-bit"));
}

TEST_CASE("LoadImage turns a photo upright by its EXIF Orientation, depth as stored",
          "[preprocess]") {
  if (!mpr::test::HaveDataset("gardens_point/day_left/Image000.jpg")) return;
  mpr::test::TempDir dir;
  const cv::Mat upright =
      cv::imread(mpr::test::DatasetPath("gardens_point/day_left/Image000.jpg"), cv::IMREAD_COLOR);
  REQUIRE(!upright.empty());
  REQUIRE(upright.cols != upright.rows);
  // A phone held in portrait: pixels stored turned a quarter counter-clockwise, Orientation 6
  // ("turn 90 degrees clockwise to show").
  cv::Mat stored;
  cv::rotate(upright, stored, cv::ROTATE_90_COUNTERCLOCKWISE);
  const std::vector<int> q100 = {cv::IMWRITE_JPEG_QUALITY, 100};
  REQUIRE(cv::imwrite(dir.File("upright.jpg"), upright, q100));
  REQUIRE(cv::imwrite(dir.File("turned.jpg"), stored, q100));
  {
    Exiv2::Image::AutoPtr img = Exiv2::ImageFactory::open(dir.File("turned.jpg"));
    img->readMetadata();
    img->exifData()["Exif.Image.Orientation"] = uint16_t{6};
    img->writeMetadata();
  }
  auto a = LoadImage(dir.File("upright.jpg"), Modality::kColor);
  auto b = LoadImage(dir.File("turned.jpg"), Modality::kColor);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  REQUIRE(b->size() == a->size());
  cv::Mat diff;
  cv::absdiff(*a, *b, diff);
  CHECK(cv::mean(diff)[0] < 2.0);  // the same picture, up to JPEG re-encoding
  auto ir = LoadImage(dir.File("turned.jpg"), Modality::kInfrared);
  REQUIRE(ir.ok());
  CHECK(ir->size() == a->size());
}

TEST_CASE("LoadImage refuses every truncation of a JPEG, baseline and progressive",
          "[preprocess]") {
  // A textured image (so the scan data holds stuffed FF 00 bytes), with restart markers in one
  // encoding; every cut before the end-of-image marker is refused (libjpeg alone would only
  // warn and return the image padded), the whole file and one with bytes after it are not.
  cv::Mat img(48, 64, CV_8UC3);
  cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(255));
  mpr::test::TempDir dir;
  for (const std::vector<int>& params :
       {std::vector<int>{cv::IMWRITE_JPEG_QUALITY, 95},
        std::vector<int>{cv::IMWRITE_JPEG_PROGRESSIVE, 1},
        std::vector<int>{cv::IMWRITE_JPEG_RST_INTERVAL, 2, cv::IMWRITE_JPEG_OPTIMIZE, 1}}) {
    std::vector<unsigned char> jpeg;
    REQUIRE(cv::imencode(".jpg", img, jpeg, params));
    INFO("encoding " << params[0] << ", " << jpeg.size() << " bytes");
    CHECK(map::CheckJpegComplete("x", jpeg.data(), jpeg.size()).ok());
    // The encodings hold what the walk must step over: several scans (progressive), restart
    // markers, stuffed bytes.
    size_t scans = 0, restarts = 0, stuffed = 0;
    for (size_t k = 0; k + 1 < jpeg.size(); ++k) {
      if (jpeg[k] != 0xFF) continue;
      scans += jpeg[k + 1] == 0xDA;
      restarts += jpeg[k + 1] >= 0xD0 && jpeg[k + 1] <= 0xD7;
      stuffed += jpeg[k + 1] == 0x00;
    }
    CHECK(stuffed > 0);
    if (params[0] == cv::IMWRITE_JPEG_PROGRESSIVE) CHECK(scans > 1);
    if (params[0] == cv::IMWRITE_JPEG_RST_INTERVAL) CHECK(restarts > 0);
    // Stray bytes between two segments (libjpeg skips them with a warning): still complete.
    {
      const size_t app0_end = 4 + ((static_cast<size_t>(jpeg[4]) << 8) | jpeg[5]);
      REQUIRE(jpeg[2] == 0xFF);
      std::vector<unsigned char> stray = jpeg;
      stray.insert(stray.begin() + static_cast<std::ptrdiff_t>(app0_end), {0x01, 0x02, 0x03});
      CHECK(map::CheckJpegComplete("x", stray.data(), stray.size()).ok());
    }
    size_t refused = 0;
    for (size_t n = 0; n < jpeg.size(); ++n) {  // Every cut, up to the last byte missing.
      refused += map::CheckJpegComplete("x", jpeg.data(), n).ok() ? 0 : 1;
    }
    CHECK(refused == jpeg.size() - 2);  // 0 and 1 bytes are no JPEG stream (nothing to check).
    // Through LoadImage: half the file is refused naming it; the whole file and trailing bytes
    // after the end-of-image marker load.
    const std::string half = dir.File("half.jpg"), whole = dir.File("whole.jpg");
    std::ofstream(half, std::ios::binary)
        .write(reinterpret_cast<const char*>(jpeg.data()),
               static_cast<std::streamsize>(jpeg.size() / 2));
    auto bad = LoadImage(half, Modality::kColor);
    REQUIRE_FALSE(bad.ok());
    CHECK_THAT(bad.status().message(), Catch::Contains("half.jpg") && Catch::Contains("truncated"));
    std::vector<unsigned char> padded = jpeg;
    padded.insert(padded.end(), {0x00, 0x00, 'x', 'y'});
    std::ofstream(whole, std::ios::binary)
        .write(reinterpret_cast<const char*>(padded.data()),
               static_cast<std::streamsize>(padded.size()));
    auto good = LoadImage(whole, Modality::kColor);
    REQUIRE(good.ok());
    CHECK(good->size() == img.size());
  }
  // Not a JPEG: nothing to check here.
  const unsigned char png[] = {0x89, 'P', 'N', 'G'};
  CHECK(map::CheckJpegComplete("x", png, sizeof png).ok());
}

TEST_CASE("CheckImageBytes: a PNG cut anywhere, and sizes over the limit", "[preprocess]") {
  mpr::test::TempDir dir;
  cv::Mat img(48, 64, CV_8UC3);
  cv::randu(img, 0, 255);
  cv::Mat depth(48, 64, CV_16UC1);
  cv::randu(depth, 0, 60000);
  for (const cv::Mat& m : {img, depth}) {
    std::vector<unsigned char> png;
    REQUIRE(cv::imencode(".png", m, png));
    CHECK(map::CheckImageBytes("x", png.data(), png.size()).ok());
    size_t refused = 0;
    for (size_t n = 0; n < png.size(); ++n) {  // Every cut, up to the last byte missing.
      refused += map::CheckImageBytes("x", png.data(), n).ok() ? 0 : 1;
    }
    CHECK(refused == png.size() - 8);  // under 8 bytes: no PNG signature, nothing to check
    // Its size against a limit below it (64 x 48 = 3072 pixels).
    CHECK(map::CheckImageBytes("x", png.data(), png.size(), 3072).ok());
    Status over = map::CheckImageBytes("x", png.data(), png.size(), 3071);
    CHECK(over.code() == map::StatusCode::kInvalidArgument);
    CHECK_THAT(over.message(), Catch::Contains("x: PNG of 64 x 48 pixels, more than the 3071"));
    // Through LoadImage: a cut PNG is named truncated (OpenCV alone says it cannot read it).
    const std::string half = dir.File("half.png");
    std::ofstream(half, std::ios::binary)
        .write(reinterpret_cast<const char*>(png.data()),
               static_cast<std::streamsize>(png.size() / 2));
    auto bad = LoadImage(half, m.depth() == CV_8U ? Modality::kColor : Modality::kDepth);
    REQUIRE_FALSE(bad.ok());
    CHECK_THAT(bad.status().message(), Catch::Contains("half.png: truncated PNG"));
  }
  // Headers that claim 30000 x 30000 pixels (2.7 GB decoded) are refused before decoding.
  std::vector<unsigned char> png, jpeg;
  REQUIRE(cv::imencode(".png", img, png));
  REQUIRE(cv::imencode(".jpg", img, jpeg));
  for (int k : {16, 20}) {  // IHDR width, height (big-endian 32-bit)
    png[k] = 0;
    png[k + 1] = 0;
    png[k + 2] = 30000 >> 8;
    png[k + 3] = 30000 & 0xFF;
  }
  size_t sof = 0;
  for (size_t k = 2; k + 1 < jpeg.size() && sof == 0; ++k) {
    if (jpeg[k] == 0xFF && jpeg[k + 1] == 0xC0) sof = k;
  }
  REQUIRE(sof > 0);
  for (size_t k : {sof + 5, sof + 7}) {  // height, width (big-endian 16-bit)
    jpeg[k] = 30000 >> 8;
    jpeg[k + 1] = 30000 & 0xFF;
  }
  for (const auto& [name, bytes] : {std::pair{"big.png", png}, std::pair{"big.jpg", jpeg}}) {
    const std::string path = dir.File(name);
    std::ofstream(path, std::ios::binary)
        .write(reinterpret_cast<const char*>(bytes.data()),
               static_cast<std::streamsize>(bytes.size()));
    auto big = LoadImage(path, Modality::kColor);
    REQUIRE_FALSE(big.ok());
    CHECK_THAT(big.status().message(),
               Catch::Contains(name) && Catch::Contains("of 30000 x 30000 pixels, more than the " +
                                                        std::to_string(map::kMaxImagePixels)));
  }
}

TEST_CASE("Preprocess refuses tiny images and extreme enlargement", "[preprocess]") {
  for (const cv::Size size : {cv::Size(1, 1), cv::Size(7, 40), cv::Size(40, 7)}) {
    auto r = Preprocess(cv::Mat(size, CV_8UC3, cv::Scalar(1, 2, 3)), Modality::kColor, 32, 32);
    REQUIRE_FALSE(r.ok());
    CHECK_THAT(r.status().message(),
               Catch::Contains(std::to_string(size.width) + "x" + std::to_string(size.height)) &&
                   Catch::Contains("8x8 px minimum"));
  }
  // 40x30 -> 320x240 is exactly 8x per side: accepted; one pixel more is refused.
  CHECK(Preprocess(cv::Mat(30, 40, CV_8UC1, cv::Scalar(9)), Modality::kInfrared, 320, 240).ok());
  auto big = Preprocess(cv::Mat(30, 40, CV_16UC1, cv::Scalar(900)), Modality::kDepth, 321, 240);
  REQUIRE_FALSE(big.ok());
  CHECK_THAT(big.status().message(),
             Catch::Contains("depth image is 40x30") && Catch::Contains("more than 8x"));
}

TEST_CASE("depth preprocessing keeps 16-bit values and uses nearest neighbour", "[preprocess]") {
  if (!mpr::test::HaveDataset("sevenscenes_stairs_mini/seq-02/frame-000001.depth.png")) return;
  auto depth =
      LoadImage(mpr::test::DatasetPath("sevenscenes_stairs_mini/seq-02/frame-000001.depth.png"),
                Modality::kDepth);
  REQUIRE(depth.ok());
  auto small = Preprocess(*depth, Modality::kDepth, 320, 240);
  REQUIRE(small.ok());
  CHECK(small->type() == CV_16UC1);
  CHECK(small->size() == cv::Size(320, 240));
  // Every output value exists in the input (nothing blended), and the range is kept.
  std::set<uint16_t> values(depth->begin<uint16_t>(), depth->end<uint16_t>());
  size_t foreign = 0;
  for (auto it = small->begin<uint16_t>(); it != small->end<uint16_t>(); ++it) {
    foreign += values.count(*it) == 0;
  }
  CHECK(foreign == 0);
  double in_max = 0, out_max = 0;
  cv::minMaxLoc(*depth, nullptr, &in_max);
  cv::minMaxLoc(*small, nullptr, &out_max);
  CHECK(out_max > 255);
  CHECK(out_max <= in_max);
  // Exactly OpenCV's nearest-neighbour sampling of the 2x grid.
  cv::Mat expected;
  cv::resize(*depth, expected, cv::Size(320, 240), 0, 0, cv::INTER_NEAREST);
  CHECK(cv::countNonZero(expected != *small) == 0);
  // Color at the same size is area-averaged (a blend), as documented.
  auto color =
      LoadImage(mpr::test::DatasetPath("sevenscenes_stairs_mini/seq-02/frame-000001.color.jpg"),
                Modality::kColor);
  REQUIRE(color.ok());
  auto csmall = Preprocess(*color, Modality::kColor, 320, 240);
  REQUIRE(csmall.ok());
  CHECK(csmall->type() == CV_8UC3);
  cv::Mat area;
  cv::resize(*color, area, cv::Size(320, 240), 0, 0, cv::INTER_AREA);
  CHECK(cv::norm(area, *csmall, cv::NORM_INF) == 0);
  // Wrong type for the modality is an error value naming the modality.
  auto wrong = Preprocess(*color, Modality::kDepth, 320, 240);
  REQUIRE_FALSE(wrong.ok());
  CHECK_THAT(wrong.status().message(), Catch::Contains("depth"));
  CHECK_FALSE(Preprocess(*color, Modality::kColor, 2, 240).ok());
}

TEST_CASE("DepthTo8Bit follows the documented mapping", "[preprocess]") {
  cv::Mat d(1, 8, CV_16UC1);
  const uint16_t v[8] = {0, 65535, 100, 300, 8000, 9000, 4150, 600};
  for (int i = 0; i < 8; ++i) d.at<uint16_t>(0, i) = v[i];
  DepthConversion lin;
  cv::Mat l = DepthTo8Bit(d, lin);
  REQUIRE(l.type() == CV_8UC1);
  CHECK(l.at<uint8_t>(0, 0) == 0);    // invalid
  CHECK(l.at<uint8_t>(0, 1) == 0);    // invalid
  CHECK(l.at<uint8_t>(0, 2) == 1);    // clamped to min
  CHECK(l.at<uint8_t>(0, 3) == 1);    // min
  CHECK(l.at<uint8_t>(0, 4) == 255);  // max
  CHECK(l.at<uint8_t>(0, 5) == 255);  // clamped to max
  CHECK(l.at<uint8_t>(0, 6) == 128);  // midpoint: 1 + round(127)
  DepthConversion inv;
  inv.scale = DepthConversion::Scale::kInverse;
  cv::Mat i8 = DepthTo8Bit(d, inv);
  CHECK(i8.at<uint8_t>(0, 3) == 255);  // near is bright
  CHECK(i8.at<uint8_t>(0, 4) == 1);
  const double t = (1.0 / 600 - 1.0 / 8000) / (1.0 / 300 - 1.0 / 8000);
  CHECK(i8.at<uint8_t>(0, 7) == 1 + std::lround(254 * t));
  cv::Mat d8(2, 2, CV_8UC1, cv::Scalar(42));
  CHECK(cv::countNonZero(DepthTo8Bit(d8, lin) != d8) == 0);
  CHECK(DepthTo8Bit(cv::Mat(2, 2, CV_32FC1), lin).empty());

  auto json = inv.ToJson();
  auto back = DepthConversion::FromJson(json);
  REQUIRE(back.ok());
  CHECK(back->ToJson() == json);
  auto bad = DepthConversion::FromJson({{"min_mm", 9000}});
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), Catch::Contains("max_mm"));
  CHECK_FALSE(DepthConversion::FromJson({{"scale", "log"}}).ok());
  CHECK_FALSE(DepthConversion::FromJson({{"near", 1}}).ok());
}

}  // namespace
}  // namespace mpr::match
