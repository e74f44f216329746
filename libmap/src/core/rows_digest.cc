// ChannelRowsDigest (rows_digest.h): the byte stream is documented there.
#include "mpr/map/core/rows_digest.h"

#include <openssl/evp.h>

#include <cstring>
#include <vector>

#include "mpr/map/core/channel_storage.h"

namespace mpr::map {
namespace {

bool LittleEndianHost() {
  const uint32_t one = 1;
  unsigned char b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

std::string Hex(const unsigned char* d, unsigned n) {
  static const char* k = "0123456789abcdef";
  std::string s;
  for (unsigned i = 0; i < n; ++i) {
    s.push_back(k[d[i] >> 4]);
    s.push_back(k[d[i] & 15]);
  }
  return s;
}

}  // namespace

struct ChannelRowsDigest::Impl {
  EVP_MD_CTX* ctx = nullptr;
  bool ok = false;  // false: OpenSSL could not start or feed SHA-256; Finish gives "".
  bool little = LittleEndianHost();

  Impl() {
    ctx = EVP_MD_CTX_new();
    ok = ctx != nullptr && EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr) == 1;
  }
  ~Impl() { EVP_MD_CTX_free(ctx); }

  void Bytes(const void* p, size_t n) {
    if (ok && n > 0) ok = EVP_DigestUpdate(ctx, p, n) == 1;
  }
  void Text(const std::string& s) { Bytes(s.c_str(), s.size() + 1); }
  // Values of 4 or 8 bytes, little-endian whatever the host.
  template <typename T>
  void Values(const T* v, size_t n) {
    static_assert(sizeof(T) == 4 || sizeof(T) == 8, "4- or 8-byte values");
    if (little) return Bytes(v, n * sizeof(T));
    std::vector<unsigned char> out(n * sizeof(T));
    for (size_t i = 0; i < n; ++i) {
      unsigned char b[sizeof(T)];
      std::memcpy(b, &v[i], sizeof(T));
      for (size_t k = 0; k < sizeof(T); ++k) out[i * sizeof(T) + k] = b[sizeof(T) - 1 - k];
    }
    Bytes(out.data(), out.size());
  }
  void Int64(int64_t v) { Values(&v, 1); }
};

ChannelRowsDigest::ChannelRowsDigest(const Channel& header, int64_t rows)
    : impl_(std::make_unique<Impl>()) {
  Impl& d = *impl_;
  d.Text("mpr-channel-rows-v1");
  d.Text(header.metric);
  d.Text(header.element_type == ElementType::kFloat32 ? "float32" : "uint8");
  d.Text(StorageName(header));
  d.Int64(header.dimension);
  d.Int64(rows);
  d.Int64(static_cast<int64_t>(header.quant_offset.size()));
  d.Values(header.quant_offset.data(), header.quant_offset.size());
  d.Int64(static_cast<int64_t>(header.quant_scale.size()));
  d.Values(header.quant_scale.data(), header.quant_scale.size());
}

ChannelRowsDigest::~ChannelRowsDigest() = default;
ChannelRowsDigest::ChannelRowsDigest(ChannelRowsDigest&&) noexcept = default;
ChannelRowsDigest& ChannelRowsDigest::operator=(ChannelRowsDigest&&) noexcept = default;

void ChannelRowsDigest::Add(const Channel& piece) {
  if (impl_ == nullptr) return;
  Impl& d = *impl_;
  if (piece.sparse()) {
    for (size_t r = 0; r + 1 < piece.bow_indptr.size(); ++r) {
      const int64_t lo = piece.bow_indptr[r], hi = piece.bow_indptr[r + 1];
      const uint32_t count = static_cast<uint32_t>(hi - lo);
      d.Values(&count, 1);
      d.Values(piece.bow_word.data() + lo, static_cast<size_t>(hi - lo));
      d.Values(piece.bow_weight.data() + lo, static_cast<size_t>(hi - lo));
    }
  } else if (piece.element_type == ElementType::kFloat32) {
    d.Values(piece.f32.data(), piece.f32.size());
  } else {
    d.Bytes(piece.u8.data(), piece.u8.size());
  }
}

std::string ChannelRowsDigest::Finish() {
  if (impl_ == nullptr) return "";
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned len = 0;
  const bool ok = impl_->ok && EVP_DigestFinal_ex(impl_->ctx, md, &len) == 1;
  impl_.reset();
  return ok ? Hex(md, len) : std::string();
}

std::string ChannelRowsSha256(const Channel& c) {
  ChannelRowsDigest d(c, c.num_rows());
  d.Add(c);
  return d.Finish();
}

}  // namespace mpr::map
