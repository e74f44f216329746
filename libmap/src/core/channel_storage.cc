#include "mpr/map/core/channel_storage.h"

#include "mpr/map/core/enum_names.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <nlohmann/json.hpp>

namespace mpr::map {
namespace {

std::string Quote(const std::string& s) { return "'" + s + "'"; }

int MaxCode(Quantization q) { return (1 << QuantizationBits(q)) - 1; }

// Trains offset/scale on `rows` (n x dim floats) and writes the packed codes.
void Quantize(const std::vector<float>& rows, int64_t dim, Quantization q, Channel* c) {
  const int64_t n = dim > 0 ? static_cast<int64_t>(rows.size()) / dim : 0;
  std::vector<float> lo(static_cast<size_t>(dim), std::numeric_limits<float>::infinity());
  std::vector<float> hi(static_cast<size_t>(dim), -std::numeric_limits<float>::infinity());
  for (int64_t j = 0; j < n; ++j) {
    const float* r = rows.data() + j * dim;
    for (int64_t d = 0; d < dim; ++d) {
      lo[d] = std::min(lo[d], r[d]);
      hi[d] = std::max(hi[d], r[d]);
    }
  }
  const int max_code = MaxCode(q);
  c->quant_offset.assign(static_cast<size_t>(dim), 0.0f);
  c->quant_scale.assign(static_cast<size_t>(dim), 0.0f);
  for (int64_t d = 0; d < dim; ++d) {
    if (n == 0) continue;
    c->quant_offset[d] = lo[d];
    // hi - lo in double: the float difference of two large values of opposite sign could
    // overflow to inf.
    const double range = static_cast<double>(hi[d]) - static_cast<double>(lo[d]);
    c->quant_scale[d] = static_cast<float>(range / max_code);
  }
  const int64_t row_bytes = CodeBytes(dim, q);
  c->u8.assign(static_cast<size_t>(n * row_bytes), 0);
  for (int64_t j = 0; j < n; ++j) {
    const float* r = rows.data() + j * dim;
    uint8_t* out = c->u8.data() + j * row_bytes;
    for (int64_t d = 0; d < dim; ++d) {
      const float s = c->quant_scale[d];
      int code = 0;
      if (s > 0) {
        const double v = std::nearbyint((static_cast<double>(r[d]) - c->quant_offset[d]) / s);
        code = static_cast<int>(std::clamp(v, 0.0, static_cast<double>(max_code)));
      }
      if (q == Quantization::kQ8) {
        out[d] = static_cast<uint8_t>(code);
      } else {
        out[d >> 1] |= static_cast<uint8_t>((d & 1) ? code << 4 : code);
      }
    }
  }
  c->f32.clear();
  c->f32.shrink_to_fit();
  c->element_type = ElementType::kUint8;
  c->quantization = q;
}

// The float rows of an l2 channel of any storage.
std::vector<float> FloatRows(const Channel& c) {
  if (!c.quantized()) return c.f32;
  const int64_t n = c.num_rows();
  std::vector<float> rows(static_cast<size_t>(n * c.dimension));
  for (int64_t j = 0; j < n; ++j) DecodeRow(c, j, rows.data() + j * c.dimension);
  return rows;
}

}  // namespace

const char* QuantizationName(Quantization q) {
  static constexpr EnumName<Quantization> kNames[] = {
      {Quantization::kQ8, "q8"}, {Quantization::kQ4, "q4"}, {Quantization::kNone, "none"}};
  return NameOf(kNames, q, "none");
}

int QuantizationBits(Quantization q) {
  switch (q) {
    case Quantization::kQ8:
      return 8;
    case Quantization::kQ4:
      return 4;
    case Quantization::kNone:
      break;
  }
  return 32;
}

Result<Quantization> ParseStorage(const std::string& text) {
  if (text == "float32") return Quantization::kNone;
  if (text == "q8") return Quantization::kQ8;
  if (text == "q4") return Quantization::kQ4;
  return Status::InvalidArgument("storage " + Quote(text) + " is not float32, q8 or q4");
}

std::string StorageName(const Channel& c) {
  if (c.sparse()) return "sparse";
  if (c.quantized()) return QuantizationName(c.quantization);
  return c.element_type == ElementType::kFloat32 ? "float32" : "binary";
}

int64_t CodeBytes(int64_t dimension, Quantization q) {
  return q == Quantization::kQ4 ? (dimension + 1) / 2 : dimension;
}

int64_t RowBytes(const Channel& c) {
  if (c.sparse()) return 0;
  if (c.quantized()) return CodeBytes(c.dimension, c.quantization);
  return c.element_type == ElementType::kFloat32 ? c.dimension * 4 : c.dimension;
}

Quantization StorageSpec::For(const Channel& c) const {
  auto it = per_channel.find(c.name);
  if (it != per_channel.end()) return it->second;
  return all ? *all : c.quantization;
}

nlohmann::json StorageSpec::ToJson() const {
  nlohmann::json j = nlohmann::json::object();
  auto name = [](Quantization q) {
    return q == Quantization::kNone ? std::string("float32") : std::string(QuantizationName(q));
  };
  if (all) j["all"] = name(*all);
  for (const auto& [channel, q] : per_channel) j["per_channel"][channel] = name(q);
  return j;
}

Result<StorageSpec> ParseStorageSpec(const std::vector<std::string>& items) {
  StorageSpec spec;
  for (const std::string& item : items) {
    const size_t eq = item.find('=');
    if (eq == std::string::npos) {
      auto q = ParseStorage(item);
      if (!q.ok()) return q.status();
      if (spec.all) {
        return Status::InvalidArgument("storage " + Quote(item) +
                                       ": the default storage is given twice");
      }
      spec.all = *q;
      continue;
    }
    const std::string channel = item.substr(0, eq);
    if (channel.empty()) {
      return Status::InvalidArgument("storage " + Quote(item) + ": expected CHANNEL=STORAGE");
    }
    auto q = ParseStorage(item.substr(eq + 1));
    if (!q.ok()) return q.status().WithContext("storage " + Quote(item));
    if (!spec.per_channel.emplace(channel, *q).second) {
      return Status::InvalidArgument("storage " + Quote(item) + ": channel " + Quote(channel) +
                                     " is given twice");
    }
  }
  return spec;
}

Status ConvertChannelStorage(Channel* c, Quantization q) {
  if (c->metric != "l2" || c->sparse()) {
    return Status::InvalidArgument("channel " + Quote(c->name) + " (metric " + c->metric +
                                   ", storage " + StorageName(*c) +
                                   ") cannot be quantised: only l2 channels can");
  }
  if (q == c->quantization) return Status::Ok();
  c->rows_sha256.clear();  // Other rows from here on: the stored digest no longer holds.
  if (!c->quantized()) {
    for (size_t k = 0; k < c->f32.size(); ++k) {
      if (!std::isfinite(c->f32[k])) {
        return Status::InvalidArgument("channel " + Quote(c->name) + ": row " +
                                       std::to_string(k / c->dimension) + " element " +
                                       std::to_string(k % c->dimension) + " is not finite");
      }
    }
  }
  std::vector<float> rows = FloatRows(*c);
  if (q == Quantization::kNone) {
    c->f32 = std::move(rows);
    c->u8.clear();
    c->u8.shrink_to_fit();
    c->quant_offset.clear();
    c->quant_scale.clear();
    c->element_type = ElementType::kFloat32;
    c->quantization = Quantization::kNone;
    return Status::Ok();
  }
  Quantize(rows, c->dimension, q, c);
  return Status::Ok();
}

Status ApplyStorage(const StorageSpec& spec, RouteMap* map) {
  std::string l2;
  for (const Channel& c : map->channels) {
    if (c.metric == "l2" && !c.sparse()) l2 += (l2.empty() ? "" : ", ") + c.name;
  }
  for (const auto& [name, q] : spec.per_channel) {
    const Channel* c = map->FindChannel(name);
    if (c == nullptr || c->metric != "l2" || c->sparse()) {
      return Status::InvalidArgument(
          "storage: " + Quote(name) +
          (c == nullptr ? " is not a channel of the map" : " is not an l2 (float) channel") +
          " (l2 channels: " + (l2.empty() ? "none" : l2) + ")");
    }
  }
  for (Channel& c : map->channels) {
    if (c.metric != "l2" || c.sparse()) continue;
    MPR_RETURN_IF_ERROR(ConvertChannelStorage(&c, spec.For(c)));
  }
  return Status::Ok();
}

void DecodeRow(const Channel& c, int64_t j, float* out) {
  const int64_t dim = c.dimension;
  if (!c.quantized()) {
    std::copy(c.f32.begin() + j * dim, c.f32.begin() + (j + 1) * dim, out);
    return;
  }
  const uint8_t* row = c.u8.data() + j * CodeBytes(dim, c.quantization);
  for (int64_t d = 0; d < dim; ++d) {
    out[d] =
        c.quant_offset[d] + c.quant_scale[d] * static_cast<float>(CodeAt(row, d, c.quantization));
  }
}

}  // namespace mpr::map
