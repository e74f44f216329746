#include "mpr/match/matcher/map_view.h"

#include "mpr/match/matcher/calibration.h"

#include <algorithm>
#include <cmath>
#include <new>
#include <utility>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/match/descriptors/distance.h"
#include "mpr/match/descriptors/orb_bow.h"

namespace mpr::match {
namespace {

std::string Quote(const std::string& s) { return "'" + s + "'"; }

// Consistency of everything the view and the matcher index into. Cheap (O(frames + entries)),
// so it runs for files and in-memory maps alike; untrusted maps cannot make the matcher read
// out of bounds.
// `segment`: each frame's segment (the view's frame table).
Status CheckMatchable(const map::RouteMap& m, const std::vector<int32_t>& segment) {
  const int64_t n = static_cast<int64_t>(segment.size());
  if (n == 0) return Status::Corrupt("the map has no frames");
  if (m.segments.empty()) return Status::Corrupt("the map has no segments");
  int64_t next = 0;
  for (size_t s = 0; s < m.segments.size(); ++s) {
    const map::Segment& seg = m.segments[s];
    if (seg.first_frame != next || seg.frame_count < 1 || seg.frame_count > n - next) {
      return Status::Corrupt("segments[" + std::to_string(s) + "] covers frames " +
                             std::to_string(seg.first_frame) + " + " +
                             std::to_string(seg.frame_count) + ", expected to start at " +
                             std::to_string(next) + " within " + std::to_string(n) + " frames");
    }
    for (int64_t j = seg.first_frame; j < seg.first_frame + seg.frame_count; ++j) {
      if (segment[static_cast<size_t>(j)] != static_cast<int32_t>(s)) {
        return Status::Corrupt("frames[" + std::to_string(j) +
                               "].segment = " + std::to_string(segment[static_cast<size_t>(j)]) +
                               ", but segments[" + std::to_string(s) + "] covers it");
      }
    }
    next += seg.frame_count;
  }
  if (next != n) {
    return Status::Corrupt("segments cover " + std::to_string(next) + " of " + std::to_string(n) +
                           " frames");
  }
  if (m.image_width < 8 || m.image_height < 8) {
    return Status::Corrupt("image size " + std::to_string(m.image_width) + "x" +
                           std::to_string(m.image_height) + " is too small");
  }
  for (const map::Channel& c : m.channels) {
    const std::string where = "channel " + Quote(c.name) + ": ";
    auto metric = ParseMetric(c.metric);
    if (!metric.ok()) return Status::Corrupt(where + metric.status().message());
    if (c.dimension <= 0) return Status::Corrupt(where + "dimension must be > 0");
    if (*metric == Metric::kBowL1) {
      if (!c.sparse()) return Status::Corrupt(where + "metric bow_l1 needs kind 'bow'");
    } else {
      const bool want_f32 = *metric == Metric::kL2 && !c.quantized();
      const auto want_type = want_f32 ? map::ElementType::kFloat32 : map::ElementType::kUint8;
      if (c.sparse() || c.element_type != want_type || (c.quantized() && *metric != Metric::kL2)) {
        return Status::Corrupt(where + "metric " + c.metric + " needs dense " +
                               (want_f32 ? "float32" : "uint8") + " rows" +
                               (c.quantized() ? " (quantised: metric l2 only)" : ""));
      }
      const size_t size = want_f32 ? c.f32.size() : c.u8.size();
      const size_t row =
          want_f32 ? static_cast<size_t>(c.dimension) : static_cast<size_t>(map::RowBytes(c));
      if (size != static_cast<size_t>(n) * row) {
        return Status::Corrupt(where + "holds " + std::to_string(size) + " elements, expected " +
                               std::to_string(n) + " frames x " + std::to_string(row));
      }
      if (c.quantized()) {
        const size_t dim = static_cast<size_t>(c.dimension);
        if (c.quant_offset.size() != dim || c.quant_scale.size() != dim) {
          return Status::Corrupt(where + "quant_offset/quant_scale must have " +
                                 std::to_string(dim) + " values each (have " +
                                 std::to_string(c.quant_offset.size()) + ", " +
                                 std::to_string(c.quant_scale.size()) + ")");
        }
        for (size_t d = 0; d < dim; ++d) {
          if (!std::isfinite(c.quant_offset[d]) || !std::isfinite(c.quant_scale[d])) {
            return Status::Corrupt(where + "quant_offset/quant_scale[" + std::to_string(d) +
                                   "] is not finite");
          }
        }
      }
    }
    if (c.num_rows() != n) {
      return Status::Corrupt(where + "has " + std::to_string(c.num_rows()) + " rows for " +
                             std::to_string(n) + " frames");
    }
  }
  return Status::Ok();
}

}  // namespace

Result<std::string> CanonicalChannelName(const std::string& name) {
  auto parsed = ParseChannelName(name);
  if (!parsed.ok()) return parsed.status();
  return parsed->ToString();
}

Status MapViewOptions::Validate() const {
  for (size_t i = 0; i < channels.size(); ++i) {
    auto c = CanonicalChannelName(channels[i]);
    if (!c.ok()) {
      return Status::InvalidArgument("channels[" + std::to_string(i) + "] = " + Quote(channels[i]) +
                                     ": " + c.status().message());
    }
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// ChannelView

Status ChannelView::CheckDescriptor(const Descriptor& query) const {
  const std::string where = "descriptor for channel " + Quote(name()) + ": ";
  switch (metric_) {
    case Metric::kL2:
      if (static_cast<int64_t>(query.f32.size()) != dimension()) {
        return Status::InvalidArgument(
            where + "expected " + std::to_string(dimension()) + " floats, got " +
            std::to_string(query.f32.size()) +
            (query.f32.empty() && !query.u8.empty() ? " (bytes were given)" : ""));
      }
      // A NaN or infinite element makes every distance NaN or infinite: no frame is nearest.
      for (size_t e = 0; e < query.f32.size(); ++e) {
        if (!std::isfinite(query.f32[e])) {
          return Status::InvalidArgument(where + "element " + std::to_string(e) + " is " +
                                         (std::isnan(query.f32[e]) ? "NaN" : "infinite"));
        }
      }
      break;
    case Metric::kHamming:
      if (static_cast<int64_t>(query.u8.size()) != dimension()) {
        return Status::InvalidArgument(
            where + "expected " + std::to_string(dimension()) + " bytes, got " +
            std::to_string(query.u8.size()) +
            (query.u8.empty() && !query.f32.empty() ? " (floats were given)" : ""));
      }
      break;
    case Metric::kBowL1:
      if (!query.f32.empty() || !query.u8.empty()) {
        return Status::InvalidArgument(where + "a bag of words is expected, got " +
                                       (query.f32.empty() ? "bytes" : "floats"));
      }
      for (size_t e = 0; e < query.bow.size(); ++e) {
        if (static_cast<int64_t>(query.bow[e].first) >= dimension()) {
          return Status::InvalidArgument(where + "BoW word " + std::to_string(query.bow[e].first) +
                                         " of entry " + std::to_string(e) +
                                         " is not a word of the map's vocabulary (0.." +
                                         std::to_string(dimension() - 1) + ")");
        }
        if (e > 0 && query.bow[e].first <= query.bow[e - 1].first) {
          return Status::InvalidArgument(where + "BoW words must be strictly increasing (entry " +
                                         std::to_string(e) + ")");
        }
        if (!(std::isfinite(query.bow[e].second) && query.bow[e].second > 0)) {
          return Status::InvalidArgument(where + "BoW weight of entry " + std::to_string(e) +
                                         " must be finite and > 0");
        }
      }
      break;
  }
  return Status::Ok();
}

Result<BestMatch> ChannelView::FindBest(const Descriptor& query,
                                        const std::vector<int64_t>* candidates) const {
  MPR_RETURN_IF_ERROR(CheckDescriptor(query));
  BestMatch best;
  const int64_t count = candidates ? static_cast<int64_t>(candidates->size()) : num_rows_;
  if (count == 0) return best;
  const size_t dim = static_cast<size_t>(dimension());
  auto frame_at = [&](int64_t r) { return candidates ? (*candidates)[r] : r; };
  switch (metric_) {
    case Metric::kL2: {
      // Float rows take the query as it is; quantised rows query - offset (one copy per call).
      const std::vector<float> shifted = PrepareL2(query);
      const float* prepared = data_->quantized() ? shifted.data() : query.f32.data();
      float best_sq = 0;
      for (int64_t r = 0; r < count; ++r) {
        const int64_t j = frame_at(r);
        const float d = SquaredL2ToRow(prepared, j);
        if (d < best_sq || (best.frame < 0 && !std::isnan(d))) {  // Strict: lowest j on ties.
          best_sq = d;
          best.frame = j;
        }
      }
      if (best.frame >= 0) best.distance = std::sqrt(static_cast<double>(best_sq));
      break;
    }
    case Metric::kHamming: {
      const uint8_t* rows = data_->u8.data();
      const uint8_t* q = query.u8.data();
      int best_bits = 0;
      for (int64_t r = 0; r < count; ++r) {
        const int64_t j = frame_at(r);
        const int d = HammingDistance(q, rows + static_cast<size_t>(j) * dim, dim);
        if (best.frame < 0 || d < best_bits) {
          best_bits = d;
          best.frame = j;
        }
      }
      best.distance = best_bits;
      break;
    }
    case Metric::kBowL1: {
      const auto [row, sim] = bow_->Best(query.bow, candidates);
      if (row >= 0 && sim > 0) {
        best.frame = row;
        best.distance = sim;
      }
      break;
    }
  }
  return best;
}

std::vector<float> ChannelView::PrepareL2(const Descriptor& query) const {
  if (!data_->quantized()) return {};
  std::vector<float> r(query.f32.size());
  for (size_t d = 0; d < r.size(); ++d) r[d] = query.f32[d] - data_->quant_offset[d];
  return r;
}

float ChannelView::SquaredL2ToRow(const float* prepared, int64_t j) const {
  const size_t dim = static_cast<size_t>(dimension());
  switch (data_->quantization) {
    case map::Quantization::kQ8:
      return SquaredL2DistanceQ8(prepared, data_->quant_scale.data(),
                                 data_->u8.data() + static_cast<size_t>(j) * dim, dim);
    case map::Quantization::kQ4:
      return SquaredL2DistanceQ4(prepared, data_->quant_scale.data(),
                                 data_->u8.data() + static_cast<size_t>(j) * ((dim + 1) / 2), dim);
    case map::Quantization::kNone:
      break;
  }
  return SquaredL2Distance(prepared, data_->f32.data() + static_cast<size_t>(j) * dim, dim);
}

Result<std::vector<double>> ChannelView::Distances(const Descriptor& query,
                                                   const std::vector<int64_t>& rows) const {
  MPR_RETURN_IF_ERROR(CheckDescriptor(query));
  for (size_t i = 0; i < rows.size(); ++i) {
    if (rows[i] < 0 || rows[i] >= num_rows_) {
      return Status::InvalidArgument("channel " + Quote(name()) + ": rows[" + std::to_string(i) +
                                     "] = " + std::to_string(rows[i]) + " is not in [0, " +
                                     std::to_string(num_rows_) + ")");
    }
  }
  std::vector<double> out(rows.size());
  const size_t dim = static_cast<size_t>(dimension());
  switch (metric_) {
    case Metric::kL2: {
      const std::vector<float> shifted = PrepareL2(query);
      const float* prepared = data_->quantized() ? shifted.data() : query.f32.data();
      for (size_t i = 0; i < rows.size(); ++i) {
        out[i] = std::sqrt(static_cast<double>(SquaredL2ToRow(prepared, rows[i])));
      }
      break;
    }
    case Metric::kHamming:
      for (size_t i = 0; i < rows.size(); ++i) {
        out[i] = HammingDistance(query.u8.data(),
                                 data_->u8.data() + static_cast<size_t>(rows[i]) * dim, dim);
      }
      break;
    case Metric::kBowL1:
      for (size_t i = 0; i < rows.size(); ++i) out[i] = BowSimilarity(query.bow, Row(rows[i]).bow);
      break;
  }
  return out;
}

Descriptor ChannelView::Row(int64_t j) const {
  Descriptor d;
  if (j < 0 || j >= num_rows_) return d;
  const map::Channel& c = *data_;
  const size_t dim = static_cast<size_t>(c.dimension);
  if (c.sparse()) {
    for (int64_t p = c.bow_indptr[j]; p < c.bow_indptr[j + 1]; ++p) {
      d.bow.emplace_back(c.bow_word[p], c.bow_weight[p]);
    }
  } else if (metric_ == Metric::kL2) {
    d.f32.resize(dim);
    map::DecodeRow(c, j, d.f32.data());
  } else {
    d.u8.assign(c.u8.begin() + j * dim, c.u8.begin() + (j + 1) * dim);
  }
  return d;
}

Result<BestMatch> ChannelView::FindBestApprox(const Descriptor& query, int ef, HnswScratch* scratch,
                                              std::vector<int64_t>* candidates) const {
  MPR_RETURN_IF_ERROR(CheckDescriptor(query));
  if (!ann_) {
    return Status::InvalidArgument("channel " + Quote(name()) +
                                   " has no ungated-search index in this map");
  }
  MPR_RETURN_IF_ERROR(ann_->Search(query, ef, scratch, candidates));
  return FindBest(query, candidates);
}

// ---------------------------------------------------------------------------------------------
// MapView

namespace {

// Runs a view constructor, turning an exception (an allocation the map's sizes ask for that
// this process cannot hold; anything unexpected) into an error value naming the map: the
// on-device API never throws.
template <typename Fn>
Result<std::shared_ptr<const MapView>> NoThrow(const std::string& source, Fn&& fn) {
  try {
    return fn();
  } catch (const std::bad_alloc&) {
    return Status::Corrupt(source +
                           ": out of memory building the matching view (the map's "
                           "declared sizes exceed what this process can hold)");
  } catch (const std::exception& e) {
    return Status::Internal(source +
                            ": unexpected exception building the matching view: " + e.what());
  } catch (...) {
    return Status::Internal(source + ": unexpected exception building the matching view");
  }
}

}  // namespace

Result<std::shared_ptr<const MapView>> MapView::Open(const std::string& path,
                                                     const MapViewOptions& options) {
  return NoThrow(path, [&] { return OpenUnguarded(path, options); });
}

Result<std::shared_ptr<const MapView>> MapView::FromRouteMap(map::RouteMap route_map,
                                                             const MapViewOptions& options,
                                                             const std::string& source) {
  return NoThrow(source.empty() ? "in-memory map" : source,
                 [&] { return FromRouteMapUnguarded(std::move(route_map), options, source); });
}

Result<std::shared_ptr<const MapView>> MapView::OpenUnguarded(const std::string& path,
                                                              const MapViewOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  map::ReadOptions read;
  for (const std::string& c : options.channels) read.channels.push_back(*CanonicalChannelName(c));
  read.load_descriptors = true;
  read.verify_checksums = options.verify_checksums;
  read.trusted_keys = options.trusted_keys;
  // The frames go straight into the compact table, block by block, without their source
  // names: the view never holds every frame as a map::MapFrame.
  auto view = std::unique_ptr<MapView>(new MapView());
  view->source_ = path;
  read.frame_sources = false;
  read.frame_sink = [&view](int64_t first, int64_t total, std::vector<map::MapFrame>* block) {
    return view->AddFrames(first, total, *block);
  };
  auto m = map::ReadRouteMap(path, read);
  if (!m.ok()) return m.status();
  view->map_ = std::move(m).value();
  return Finish(std::move(view), options);
}

Status MapView::AddFrames(int64_t first, int64_t total, const std::vector<map::MapFrame>& block) {
  if (first != num_frames() || total < first + static_cast<int64_t>(block.size())) {
    return Status::Internal("MapView: frames " + std::to_string(first) + " + " +
                            std::to_string(block.size()) + " of " + std::to_string(total) +
                            " do not continue the " + std::to_string(num_frames()) + " held");
  }
  const size_t n = static_cast<size_t>(total);
  if (first == 0) {
    id_end_.reserve(n);
    lat_deg_.reserve(n);
    lon_deg_.reserve(n);
    segment_.reserve(n);
    easting_m_.reserve(n);
    northing_m_.reserve(n);
  }
  for (const map::MapFrame& f : block) {
    ids_ += f.id;
    id_end_.push_back(ids_.size());
    lat_deg_.push_back(f.fix.lat_deg);
    lon_deg_.push_back(f.fix.lon_deg);
    segment_.push_back(f.segment);
    const bool positioned =
        f.gnss_valid() && std::isfinite(f.easting_m) && std::isfinite(f.northing_m);
    easting_m_.push_back(positioned ? f.easting_m : map::kNaN);
    northing_m_.push_back(positioned ? f.northing_m : map::kNaN);
    num_positioned_ += positioned ? 1 : 0;
  }
  if (num_frames() == total) ids_.shrink_to_fit();
  return Status::Ok();
}

int64_t MapView::frame_table_bytes() const {
  return static_cast<int64_t>(
      ids_.capacity() + id_end_.capacity() * sizeof(uint64_t) +
      (lat_deg_.capacity() + lon_deg_.capacity() + easting_m_.capacity() + northing_m_.capacity()) *
          sizeof(double) +
      segment_.capacity() * sizeof(int32_t));
}

Result<std::shared_ptr<const MapView>> MapView::FromRouteMapUnguarded(map::RouteMap route_map,
                                                                      const MapViewOptions& options,
                                                                      const std::string& source) {
  MPR_RETURN_IF_ERROR(options.Validate());
  auto view = std::unique_ptr<MapView>(new MapView());
  view->source_ = source.empty() ? "in-memory map" : source;
  const int64_t n = static_cast<int64_t>(route_map.frames.size());
  // A file's sample is checked as it is read; an in-memory one here, before any index into it.
  if (Status s = map::ValidateCalibrationData(route_map.calibration, n); !s.ok()) {
    return s.WithContext(view->source_);
  }
  MPR_RETURN_IF_ERROR(view->AddFrames(0, n, route_map.frames));
  route_map.frames = {};
  view->map_ = std::move(route_map);
  return Finish(std::move(view), options);
}

Result<std::shared_ptr<const MapView>> MapView::Finish(std::unique_ptr<MapView> view,
                                                       const MapViewOptions& options) {
  map::RouteMap& m = view->map_;
  const std::string& src = view->source_;
  // Channel selection (a file read already dropped the others; in-memory maps drop them here).
  if (!options.channels.empty()) {
    std::vector<std::string> wanted;
    for (const std::string& c : options.channels) wanted.push_back(*CanonicalChannelName(c));
    for (const std::string& w : wanted) {
      bool found = false;
      for (const map::Channel& c : m.channels) {
        auto canon = CanonicalChannelName(c.name);
        found = found || (canon.ok() && *canon == w);
      }
      if (!found) {
        std::string have;
        for (const map::Channel& c : m.channels) have += (have.empty() ? "" : ", ") + c.name;
        return Status::NotFound(src + ": the map has no channel " + Quote(w) +
                                " (it has: " + (have.empty() ? "none" : have) + ")");
      }
    }
    std::vector<map::Channel> kept;
    for (map::Channel& c : m.channels) {
      auto canon = CanonicalChannelName(c.name);
      if (canon.ok() && std::find(wanted.begin(), wanted.end(), *canon) != wanted.end()) {
        kept.push_back(std::move(c));
      }
    }
    m.channels = std::move(kept);
  }
  if (Status s = CheckMatchable(m, view->segment_); !s.ok()) return s.WithContext(src);
  // Positioned segments and the longest step between consecutive positioned frames of one
  // segment, from the frame table (frames are stored segment by segment).
  {
    const std::vector<int32_t>& seg = view->segment_;
    const std::vector<double>& e = view->easting_m_;
    const std::vector<double>& n = view->northing_m_;
    int32_t last_segment = -1;  // Of the latest positioned frame.
    for (size_t j = 0; j < seg.size(); ++j) {
      if (!std::isfinite(e[j])) continue;
      if (seg[j] != last_segment) ++view->num_positioned_segments_;
      last_segment = seg[j];
      if (j > 0 && seg[j - 1] == seg[j] && std::isfinite(e[j - 1])) {
        view->max_half_step_m_ =
            std::max(view->max_half_step_m_, 0.5 * std::hypot(e[j] - e[j - 1], n[j] - n[j - 1]));
      }
    }
  }

  const int64_t n = view->num_frames();
  view->segment_starts_.reserve(m.segments.size());
  for (const map::Segment& s : m.segments) view->segment_starts_.push_back(s.first_frame);
  if (view->num_positioned_ > 0 && (m.utm_zone < 1 || m.utm_zone > 60)) {
    return Status::Corrupt(
        src + ": frames have UTM positions but utm_zone = " + std::to_string(m.utm_zone));
  }
  if (view->num_positioned_ > 0 && m.grid.num_cells() == 0) {
    const double cell = std::isfinite(m.matcher.gnss_radius_m) && m.matcher.gnss_radius_m > 0
                            ? m.matcher.gnss_radius_m
                            : 15.0;
    auto grid = map::GridIndex::Build(view->easting_m_, view->northing_m_, cell);
    if (!grid.ok()) return grid.status().WithContext(src);
    m.grid = std::move(grid).value();
  }
  if (Status s = m.grid.Validate(view->easting_m_, view->northing_m_); !s.ok()) {
    return s.WithContext(src);
  }

  view->channels_.reserve(m.channels.size());
  for (const map::Channel& c : m.channels) {
    ChannelView cv;
    cv.data_ = &c;
    cv.num_rows_ = n;
    cv.metric_ = *ParseMetric(c.metric);
    auto mod = ParseModality(c.modality);
    if (!mod.ok()) return mod.status().WithContext(src + ": channel " + Quote(c.name));
    cv.modality_ = *mod;
    if (cv.metric_ == Metric::kBowL1) {
      auto index = BowInvertedIndex::Build(c, c.dimension);
      if (!index.ok()) return index.status().WithContext(src);
      cv.bow_.emplace(std::move(index).value());
    }
    view->channels_.push_back(std::move(cv));
  }
  // Graphs of the loaded channels (a file read loads only those; an in-memory map may still
  // carry graphs of channels the selection dropped, which are ignored).
  for (map::AnnIndexData& a : m.ann) {
    for (ChannelView& cv : view->channels_) {
      if (cv.name() != a.channel) continue;
      if (cv.metric_ == Metric::kBowL1) {
        return Status::Corrupt(src + ": ann '" + a.channel + "': a BoW channel cannot be indexed");
      }
      if (cv.ann_) return Status::Corrupt(src + ": ann '" + a.channel + "' is given twice");
      auto index = HnswIndex::Create(cv.channel(), std::move(a));
      if (!index.ok()) return index.status().WithContext(src);
      cv.ann_ = std::make_shared<const HnswIndex>(std::move(index).value());
    }
  }
  m.ann.clear();
  // A sample drawn with whole-walk exclusion (schema 1.1 and 1.2) is not the null distribution
  // of today's decision, nor is one drawn by frames alone (schema 1.3) on a map whose segments
  // may show one place twice: the matcher draws its own (mapcalibrate stores one).
  // A sample drawn before revisits within a segment were joined is current only if the map has
  // none at its radius (the table is made only then; otherwise on first use, by the
  // calibrated decision).
  const map::CalibrationData& c = m.calibration;
  const bool revisits = !c.empty() && c.exclusion == "frame" && !c.same_place_loops &&
                        !view->Revisits(map::SampleRevisitRadiusM(c))->empty();
  if (!c.empty() && map::CalibrationIsCurrent(c, view->num_positioned_segments_, revisits)) {
    view->calibration_ = std::make_shared<const Calibration>(FromCalibrationData(m.calibration));
  }
  return std::shared_ptr<const MapView>(std::move(view));
}

const ChannelView* MapView::FindChannel(const std::string& name) const {
  auto canon = CanonicalChannelName(name);
  const std::string& want = canon.ok() ? *canon : name;
  for (const ChannelView& c : channels_) {
    if (c.name() == want) return &c;
    auto cc = CanonicalChannelName(c.name());
    if (cc.ok() && *cc == want) return &c;
  }
  return nullptr;
}

std::vector<std::string> MapView::ChannelNames() const {
  std::vector<std::string> names;
  for (const ChannelView& c : channels_) {
    auto canon = CanonicalChannelName(c.name());
    names.push_back(canon.ok() ? *canon : c.name());
  }
  return names;
}

Result<std::vector<int64_t>> MapView::FramesNear(const map::GnssFix& fix, double radius_m) const {
  if (!fix.valid()) return Status::InvalidArgument("GNSS gate: the query has no valid fix");
  if (!(std::isfinite(radius_m) && radius_m > 0)) {
    return Status::InvalidArgument("GNSS gate: radius must be finite and > 0");
  }
  if (num_positioned_ == 0) {
    return Status::InvalidArgument("GNSS gate: " + source_ + " has no frame with a GNSS fix");
  }
  if (std::fabs(fix.lat_deg) > 90.0 || std::fabs(fix.lon_deg) > 180.0) {
    return Status::InvalidArgument("GNSS gate: the fix " + map::Num(fix.lat_deg) + ", " +
                                   map::Num(fix.lon_deg) + " is not a WGS84 position");
  }
  auto p = map::ToUtm(fix.lat_deg, fix.lon_deg, map_.utm_zone, map_.utm_north);
  // A valid fix that the map's zone cannot hold lies thousands of kilometres from every frame
  // (a GNSS glitch such as 0, 0, or another continent): no frame is near it.
  if (!p.ok()) return std::vector<int64_t>{};
  return map_.grid.FramesWithin(easting_m_, northing_m_, p->easting_m, p->northing_m, radius_m);
}

std::shared_ptr<const map::SegmentRevisits> MapView::Revisits(double radius_m) const {
  static const auto kNone = std::make_shared<const map::SegmentRevisits>();
  if (!(std::isfinite(radius_m) && radius_m > 0) || num_positioned_ < 3) return kNone;
  {
    std::lock_guard<std::mutex> lock(revisits_mutex_);
    for (const auto& [r, table] : revisits_) {
      if (r == radius_m) return table;
    }
  }
  // Built without the lock (it can take a second on a city-scale map), so that matchers
  // sharing the view are not held up; a table another thread built meanwhile wins.
  auto built = std::make_shared<const map::SegmentRevisits>(
      map::FindSegmentRevisits(easting_m_, northing_m_, segment_, radius_m));
  std::lock_guard<std::mutex> lock(revisits_mutex_);
  for (const auto& [r, table] : revisits_) {
    if (r == radius_m) return table;
  }
  revisits_.emplace_back(radius_m, built);
  return built;
}

std::vector<int64_t> MapView::FramesWithin(double easting_m, double northing_m,
                                           double radius_m) const {
  if (num_positioned_ == 0 || !std::isfinite(easting_m) || !std::isfinite(northing_m) ||
      !(std::isfinite(radius_m) && radius_m > 0)) {
    return {};
  }
  return map_.grid.FramesWithin(easting_m_, northing_m_, easting_m, northing_m, radius_m);
}

}  // namespace mpr::match
