#include "mpr/map/core/rows_digest.h"

#include <cstring>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "common/test_channels.h"
#include "common/test_support.h"
#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/file_util.h"

using namespace mpr::map;

namespace {

// The digest's byte stream written out by hand, as the schema describes it (this test runs on
// a little-endian host), then hashed at once: the reference for the incremental digest.
std::string Reference(const Channel& c) {
  std::string s;
  auto text = [&](const std::string& t) { s.append(t.c_str(), t.size() + 1); };
  auto raw = [&](const void* p, size_t n) { s.append(static_cast<const char*>(p), n); };
  auto i64 = [&](int64_t v) { raw(&v, 8); };
  text("mpr-channel-rows-v1");
  text(c.metric);
  text(c.element_type == ElementType::kFloat32 ? "float32" : "uint8");
  text(StorageName(c));
  i64(c.dimension);
  i64(c.num_rows());
  i64(static_cast<int64_t>(c.quant_offset.size()));
  raw(c.quant_offset.data(), c.quant_offset.size() * 4);
  i64(static_cast<int64_t>(c.quant_scale.size()));
  raw(c.quant_scale.data(), c.quant_scale.size() * 4);
  if (c.sparse()) {
    for (size_t r = 0; r + 1 < c.bow_indptr.size(); ++r) {
      const uint32_t n = static_cast<uint32_t>(c.bow_indptr[r + 1] - c.bow_indptr[r]);
      raw(&n, 4);
      raw(c.bow_word.data() + c.bow_indptr[r], n * 4);
      raw(c.bow_weight.data() + c.bow_indptr[r], n * 4);
    }
  } else if (c.element_type == ElementType::kFloat32) {
    raw(c.f32.data(), c.f32.size() * 4);
  } else {
    raw(c.u8.data(), c.u8.size());
  }
  return Sha256Hex(s.data(), s.size());
}

Channel FloatChannel(uint32_t seed, int64_t rows, int64_t dim) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  Channel c = mpr::test::ChannelHeader("gist", "color", "l2", ElementType::kFloat32, dim);
  for (int64_t i = 0; i < rows * dim; ++i) c.f32.push_back(normal(rng));
  return c;
}

Channel BinaryChannel(uint32_t seed, int64_t rows) {
  std::mt19937 rng(seed);
  Channel c = mpr::test::ChannelHeader("ldb", "color", "hamming", ElementType::kUint8, 32);
  for (int64_t i = 0; i < rows * 32; ++i) c.u8.push_back(static_cast<uint8_t>(rng()));
  return c;
}

Channel BowChannel(uint32_t seed, int64_t rows) {
  std::mt19937 rng(seed);
  Channel c = mpr::test::ChannelHeader("bow", "color", "bow_l1", ElementType::kFloat32, 1000);
  c.bow_indptr = {0};
  for (int64_t r = 0; r < rows; ++r) {
    const int n = static_cast<int>(rng() % 6);  // Rows without words too.
    for (int k = 0; k < n; ++k) {
      c.bow_word.push_back(rng() % 1000);
      c.bow_weight.push_back(static_cast<float>(rng() % 100) / 100.0f);
    }
    c.bow_indptr.push_back(static_cast<int64_t>(c.bow_word.size()));
  }
  return c;
}

// Rows [begin, end) of `c` as a channel of their own (the pieces a streamed writer gets).
Channel Piece(const Channel& c, int64_t begin, int64_t end) {
  Channel p = c.HeaderOnly();
  if (c.sparse()) {
    for (int64_t r = begin; r < end; ++r) {
      for (int64_t k = c.bow_indptr[r]; k < c.bow_indptr[r + 1]; ++k) {
        p.bow_word.push_back(c.bow_word[k]);
        p.bow_weight.push_back(c.bow_weight[k]);
      }
      p.bow_indptr.push_back(static_cast<int64_t>(p.bow_word.size()));
    }
  } else if (c.element_type == ElementType::kFloat32) {
    p.f32.assign(c.f32.begin() + begin * c.dimension, c.f32.begin() + end * c.dimension);
  } else {
    const int64_t b = RowBytes(c);
    p.u8.assign(c.u8.begin() + begin * b, c.u8.begin() + end * b);
  }
  return p;
}

}  // namespace

TEST_CASE("row digest: the schema's byte stream, fed at once or piece by piece", "[rows_digest]") {
  uint16_t probe = 1;
  unsigned char first;
  std::memcpy(&first, &probe, 1);
  REQUIRE(first == 1);  // The reference writes host order, which must be little-endian here.
  Channel q8 = FloatChannel(5, 37, 19), q4 = FloatChannel(6, 37, 19);
  REQUIRE(ConvertChannelStorage(&q8, Quantization::kQ8).ok());
  REQUIRE(ConvertChannelStorage(&q4, Quantization::kQ4).ok());
  const std::vector<Channel> channels = {FloatChannel(1, 37, 19), BinaryChannel(2, 37),  q8, q4,
                                         BowChannel(3, 37),       FloatChannel(4, 0, 19)};
  std::mt19937 rng(9);
  for (const Channel& c : channels) {
    INFO(c.name << " " << StorageName(c) << ", " << c.num_rows() << " rows");
    const std::string whole = ChannelRowsSha256(c);
    CHECK(whole == Reference(c));
    CHECK(whole.size() == 64);
    // In random pieces (empty ones included), as a streamed writer appends them.
    for (int trial = 0; trial < 5; ++trial) {
      ChannelRowsDigest d(c, c.num_rows());
      int64_t at = 0;
      while (at < c.num_rows()) {
        const int64_t n = std::min<int64_t>(c.num_rows() - at, rng() % 9);
        d.Add(Piece(c, at, at + n));
        at += n;
      }
      CHECK(d.Finish() == whole);
      CHECK(d.Finish().empty());  // Spent.
    }
  }
}

TEST_CASE("row digest: any change of the rows or of how they are stored changes it",
          "[rows_digest]") {
  const Channel f = FloatChannel(1, 20, 16);
  const std::string base = ChannelRowsSha256(f);
  std::set<std::string> seen = {base};
  Channel c = f;
  c.f32[77] = std::nextafter(c.f32[77], 10.0f);  // One ulp of one value.
  CHECK(seen.insert(ChannelRowsSha256(c)).second);
  c = f;
  c.dimension = 32;  // The same bytes read as 10 rows of 32.
  CHECK(seen.insert(ChannelRowsSha256(c)).second);
  c = f;
  c.metric = "cosine";
  CHECK(seen.insert(ChannelRowsSha256(c)).second);
  c = f;
  REQUIRE(ConvertChannelStorage(&c, Quantization::kQ8).ok());
  const std::string q8 = ChannelRowsSha256(c);
  CHECK(seen.insert(q8).second);
  c.quant_scale[3] *= 2.0f;  // Other code tables, the same codes.
  CHECK(seen.insert(ChannelRowsSha256(c)).second);
  // A BoW entry moved to the next row: the same arrays of words and weights.
  Channel b = BowChannel(3, 10);
  const std::string bow = ChannelRowsSha256(b);
  size_t r = 0;
  while (b.bow_indptr[r + 1] == b.bow_indptr[r]) ++r;
  b.bow_indptr[r + 1] -= 1;
  CHECK(ChannelRowsSha256(b) != bow);
  // The header of another channel (name, kind, params) does not enter it.
  c = f;
  c.name = "cnn/color";
  c.kind = "cnn";
  c.params = {{"any", 1}};
  CHECK(ChannelRowsSha256(c) == base);
}
