#include "mpr/map/core/channel_storage.h"

#include <cmath>
#include <random>

#include "common/test_channels.h"
#include "common/test_support.h"

using namespace mpr::map;

namespace {

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// An l2 channel of `n` random rows; dimension 3 is constant (a zero scale).
Channel RandomL2Channel(uint32_t seed, int64_t n, int64_t dim) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  Channel c = mpr::test::ChannelHeader("gist", "color", "l2", ElementType::kFloat32, dim);
  c.f32.resize(static_cast<size_t>(n * dim));
  for (int64_t j = 0; j < n; ++j) {
    for (int64_t d = 0; d < dim; ++d) {
      c.f32[j * dim + d] = d == 3 ? 0.25f : normal(rng) * (1.0f + static_cast<float>(d % 5));
    }
  }
  return c;
}

Channel HammingChannel(int64_t n) {
  Channel c = mpr::test::ChannelHeader("ldb", "color", "hamming", ElementType::kUint8, 4);
  c.u8.assign(static_cast<size_t>(n * 4), 0xA5);
  return c;
}

}  // namespace

TEST_CASE("quantisation: reconstruction within half a step, range covered", "[storage]") {
  for (Quantization q : {Quantization::kQ8, Quantization::kQ4}) {
    for (int64_t dim : {int64_t{7}, int64_t{16}, int64_t{33}}) {
      INFO(QuantizationName(q) << " dimension " << dim);
      const Channel original = RandomL2Channel(static_cast<uint32_t>(dim), 50, dim);
      Channel c = original;
      REQUIRE(ConvertChannelStorage(&c, q).ok());
      REQUIRE(c.quantization == q);
      REQUIRE(c.element_type == ElementType::kUint8);
      REQUIRE(c.f32.empty());
      REQUIRE(c.num_rows() == 50);
      REQUIRE(RowBytes(c) == (q == Quantization::kQ8 ? dim : (dim + 1) / 2));
      REQUIRE(static_cast<int64_t>(c.u8.size()) == 50 * RowBytes(c));
      const int max_code = q == Quantization::kQ8 ? 255 : 15;
      std::vector<float> row(static_cast<size_t>(dim));
      for (int64_t d = 0; d < dim; ++d) {
        float lo = INFINITY, hi = -INFINITY;
        int min_code = 1000, top_code = -1;
        for (int64_t j = 0; j < 50; ++j) {
          lo = std::min(lo, original.f32[j * dim + d]);
          hi = std::max(hi, original.f32[j * dim + d]);
          const int code = CodeAt(c.u8.data() + j * RowBytes(c), d, q);
          min_code = std::min(min_code, code);
          top_code = std::max(top_code, code);
        }
        REQUIRE(c.quant_offset[d] == lo);  // min/max training
        if (d == 3) {
          REQUIRE(c.quant_scale[d] == 0.0f);  // constant dimension
        } else {
          REQUIRE(c.quant_scale[d] == Approx((hi - lo) / max_code).epsilon(1e-6));
          REQUIRE(min_code == 0);
          REQUIRE(top_code == max_code);
        }
      }
      for (int64_t j = 0; j < 50; ++j) {
        DecodeRow(c, j, row.data());
        for (int64_t d = 0; d < dim; ++d) {
          const float err = std::fabs(row[d] - original.f32[j * dim + d]);
          REQUIRE(err <= 0.5f * c.quant_scale[d] + 1e-5f * (1.0f + std::fabs(row[d])));
        }
      }
      if (q == Quantization::kQ4 && dim % 2 == 1) {
        for (int64_t j = 0; j < 50; ++j)
          REQUIRE((c.u8[j * RowBytes(c) + RowBytes(c) - 1] >> 4) == 0);
      }
      // Back to float32: the reconstructions; and q8 <-> q4 retrains.
      Channel back = c;
      REQUIRE(ConvertChannelStorage(&back, Quantization::kNone).ok());
      REQUIRE(back.element_type == ElementType::kFloat32);
      REQUIRE(back.quant_scale.empty());
      REQUIRE(back.u8.empty());
      for (int64_t j = 0; j < 50; ++j) {
        DecodeRow(c, j, row.data());
        for (int64_t d = 0; d < dim; ++d) REQUIRE(back.f32[j * dim + d] == row[d]);
      }
      Channel other = c;
      const Quantization to = q == Quantization::kQ8 ? Quantization::kQ4 : Quantization::kQ8;
      REQUIRE(ConvertChannelStorage(&other, to).ok());
      REQUIRE(other.quantization == to);
      REQUIRE(other.num_rows() == 50);
    }
  }
}

TEST_CASE("quantisation refuses what it cannot encode", "[storage]") {
  Channel h = HammingChannel(3);
  const Status st = ConvertChannelStorage(&h, Quantization::kQ8);
  REQUIRE(st.code() == StatusCode::kInvalidArgument);
  REQUIRE(Contains(st.message(), "'ldb/color'"));
  Channel c = RandomL2Channel(1, 5, 8);
  c.f32[13] = NAN;
  const Status nan = ConvertChannelStorage(&c, Quantization::kQ8);
  REQUIRE(nan.code() == StatusCode::kInvalidArgument);
  REQUIRE(Contains(nan.message(), "row 1 element 5 is not finite"));
}

TEST_CASE("storage specs parse and apply to the l2 channels", "[storage]") {
  Result<StorageSpec> spec = ParseStorageSpec({"q8", "cnn/color=q4", "gist/depth=float32"});
  REQUIRE(spec.ok());
  REQUIRE(spec->all == Quantization::kQ8);
  REQUIRE(spec->per_channel.at("cnn/color") == Quantization::kQ4);
  REQUIRE(spec->per_channel.at("gist/depth") == Quantization::kNone);
  REQUIRE(spec->ToJson().dump() ==
          R"({"all":"q8","per_channel":{"cnn/color":"q4","gist/depth":"float32"}})");
  for (const auto& [items, expect] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"q9"}, "'q9' is not float32, q8 or q4"},
           {{"=q8"}, "expected CHANNEL=STORAGE"},
           {{"q8", "q4"}, "given twice"},
           {{"gist/color=q8", "gist/color=q4"}, "'gist/color' is given twice"},
           {{"gist/color=half"}, "'half'"}}) {
    Result<StorageSpec> bad = ParseStorageSpec(items);
    INFO(bad.status().ToString());
    REQUIRE(bad.status().code() == StatusCode::kInvalidArgument);
    REQUIRE(Contains(bad.status().message(), expect));
  }

  RouteMap m;
  m.channels.push_back(RandomL2Channel(2, 10, 12));
  m.channels.push_back(HammingChannel(10));
  StorageSpec all;
  all.all = Quantization::kQ4;
  REQUIRE(ApplyStorage(all, &m).ok());
  REQUIRE(m.channels[0].quantization == Quantization::kQ4);
  REQUIRE(StorageName(m.channels[0]) == "q4");
  REQUIRE(StorageName(m.channels[1]) == "binary");  // Hamming channels are left alone.
  REQUIRE(m.channels[1].u8 == HammingChannel(10).u8);

  StorageSpec one;
  one.per_channel["ldb/color"] = Quantization::kQ8;
  Status st = ApplyStorage(one, &m);
  REQUIRE(st.code() == StatusCode::kInvalidArgument);
  REQUIRE(Contains(st.message(), "'ldb/color' is not an l2 (float) channel"));
  REQUIRE(Contains(st.message(), "l2 channels: gist/color"));
  one.per_channel = {{"gist/infrared", Quantization::kQ8}};
  st = ApplyStorage(one, &m);
  REQUIRE(Contains(st.message(), "'gist/infrared' is not a channel of the map"));
}
