// Catch2 comparisons of route maps (test executables only).
#include <cmath>
#include <cstring>

#include <catch2/catch.hpp>

#include "map/reader/map_test_util.h"

namespace mpr::test {
namespace {

bool SameDouble(double a, double b) {
  return (std::isnan(a) && std::isnan(b)) || std::memcmp(&a, &b, sizeof(a)) == 0;
}

// Same size and the same bits (NaN payloads and the sign of zero included).
bool SameFloats(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
}

}  // namespace

void RequireVocabulariesEqual(const map::VocabularyData& a, const map::VocabularyData& b) {
  REQUIRE(a.branching == b.branching);
  REQUIRE(a.depth == b.depth);
  REQUIRE(a.descriptor_bytes == b.descriptor_bytes);
  REQUIRE(a.node_parent == b.node_parent);
  REQUIRE(a.node_descriptor == b.node_descriptor);
  REQUIRE(a.node_word == b.node_word);
  REQUIRE(a.word_idf == b.word_idf);
  REQUIRE(a.params == b.params);
  REQUIRE(a.fingerprint == b.fingerprint);
}

void RequireChannelsEqual(const map::Channel& x, const map::Channel& y) {
  INFO("channel " << x.name);
  REQUIRE(x.name == y.name);
  REQUIRE(x.kind == y.kind);
  REQUIRE(x.modality == y.modality);
  REQUIRE(x.metric == y.metric);
  REQUIRE(x.element_type == y.element_type);
  REQUIRE(x.dimension == y.dimension);
  REQUIRE(x.params == y.params);
  REQUIRE(x.f32.size() == y.f32.size());
  REQUIRE(SameFloats(x.f32, y.f32));
  REQUIRE(x.u8 == y.u8);
  REQUIRE(x.quantization == y.quantization);
  REQUIRE(x.quant_offset.size() == y.quant_offset.size());
  REQUIRE(SameFloats(x.quant_offset, y.quant_offset));
  REQUIRE(x.quant_scale.size() == y.quant_scale.size());
  REQUIRE(SameFloats(x.quant_scale, y.quant_scale));
  REQUIRE(x.bow_indptr == y.bow_indptr);
  REQUIRE(x.bow_word == y.bow_word);
  REQUIRE(x.bow_weight == y.bow_weight);
}

void RequireMapsEqual(const map::RouteMap& a, const map::RouteMap& b) {
  REQUIRE(a.schema_major == b.schema_major);
  REQUIRE(a.schema_minor == b.schema_minor);
  REQUIRE(a.image_width == b.image_width);
  REQUIRE(a.image_height == b.image_height);
  REQUIRE(a.utm_zone == b.utm_zone);
  REQUIRE(a.utm_north == b.utm_north);
  REQUIRE(a.frames.size() == b.frames.size());
  for (size_t i = 0; i < a.frames.size(); ++i) {
    INFO("frame " << i);
    const map::MapFrame& x = a.frames[i];
    const map::MapFrame& y = b.frames[i];
    REQUIRE(x.id == y.id);
    REQUIRE(SameDouble(x.timestamp_s, y.timestamp_s));
    REQUIRE(x.color_source == y.color_source);
    REQUIRE(x.depth_source == y.depth_source);
    REQUIRE(x.infrared_source == y.infrared_source);
    REQUIRE(SameDouble(x.fix.lat_deg, y.fix.lat_deg));
    REQUIRE(SameDouble(x.fix.lon_deg, y.fix.lon_deg));
    REQUIRE(SameDouble(x.fix.alt_m, y.fix.alt_m));
    REQUIRE(SameDouble(x.fix.accuracy_m, y.fix.accuracy_m));
    REQUIRE(SameDouble(x.easting_m, y.easting_m));
    REQUIRE(SameDouble(x.northing_m, y.northing_m));
    REQUIRE(x.segment == y.segment);
  }
  REQUIRE(a.segments.size() == b.segments.size());
  for (size_t s = 0; s < a.segments.size(); ++s) {
    REQUIRE(a.segments[s].name == b.segments[s].name);
    REQUIRE(a.segments[s].first_frame == b.segments[s].first_frame);
    REQUIRE(a.segments[s].frame_count == b.segments[s].frame_count);
    REQUIRE(a.segments[s].source == b.segments[s].source);
  }
  REQUIRE(a.channels.size() == b.channels.size());
  for (size_t c = 0; c < a.channels.size(); ++c) RequireChannelsEqual(a.channels[c], b.channels[c]);
  RequireVocabulariesEqual(a.vocabulary, b.vocabulary);
  REQUIRE(a.networks.size() == b.networks.size());
  for (size_t i = 0; i < a.networks.size(); ++i) {
    INFO("network " << i);
    REQUIRE(a.networks[i].sha256 == b.networks[i].sha256);
    REQUIRE(a.networks[i].file_name == b.networks[i].file_name);
    REQUIRE(a.networks[i].bytes == b.networks[i].bytes);
  }
  REQUIRE(a.matcher.weights == b.matcher.weights);
  REQUIRE(a.matcher.n_q == b.matcher.n_q);
  REQUIRE(a.matcher.v_min == b.matcher.v_min);
  REQUIRE(a.matcher.v_max == b.matcher.v_max);
  REQUIRE(a.matcher.threshold == b.matcher.threshold);
  REQUIRE(a.matcher.gnss_radius_m == b.matcher.gnss_radius_m);
  REQUIRE(a.matcher.confidence_threshold == b.matcher.confidence_threshold);
  REQUIRE(a.matcher.decision_revision == b.matcher.decision_revision);
  REQUIRE(a.grid.cell_size_m == b.grid.cell_size_m);
  REQUIRE(a.grid.cell_x == b.grid.cell_x);
  REQUIRE(a.grid.cell_y == b.grid.cell_y);
  REQUIRE(a.grid.cell_offset == b.grid.cell_offset);
  REQUIRE(a.grid.frame_index == b.grid.frame_index);
  REQUIRE(a.ann.size() == b.ann.size());
  for (size_t i = 0; i < a.ann.size(); ++i) {
    INFO("ann " << a.ann[i].channel);
    REQUIRE(a.ann[i].channel == b.ann[i].channel);
    REQUIRE(a.ann[i].method == b.ann[i].method);
    REQUIRE(a.ann[i].m == b.ann[i].m);
    REQUIRE(a.ann[i].ef_construction == b.ann[i].ef_construction);
    REQUIRE(a.ann[i].max_level == b.ann[i].max_level);
    REQUIRE(a.ann[i].entry_point == b.ann[i].entry_point);
    REQUIRE(a.ann[i].levels == b.ann[i].levels);
    REQUIRE(a.ann[i].offsets == b.ann[i].offsets);
    REQUIRE(a.ann[i].neighbors == b.ann[i].neighbors);
    REQUIRE(a.ann[i].rows_sha256 == b.ann[i].rows_sha256);
  }
  REQUIRE(a.calibration.walk_length == b.calibration.walk_length);
  REQUIRE(a.calibration.exclusion == b.calibration.exclusion);
  REQUIRE(a.calibration.same_place_radius_m == b.calibration.same_place_radius_m);
  REQUIRE(a.calibration.exclusion_radius_frames == b.calibration.exclusion_radius_frames);
  REQUIRE(a.calibration.rival_radius_frames == b.calibration.rival_radius_frames);
  REQUIRE(a.calibration.max_pseudo_queries == b.calibration.max_pseudo_queries);
  REQUIRE(a.calibration.frame == b.calibration.frame);
  REQUIRE(a.calibration.walk_start == b.calibration.walk_start);
  REQUIRE(a.calibration.channels.size() == b.calibration.channels.size());
  for (size_t c = 0; c < a.calibration.channels.size(); ++c) {
    REQUIRE(a.calibration.channels[c].channel == b.calibration.channels[c].channel);
    REQUIRE(a.calibration.channels[c].best == b.calibration.channels[c].best);
    REQUIRE(a.calibration.channels[c].ratio == b.calibration.channels[c].ratio);
  }
  REQUIRE(a.provenance.size() == b.provenance.size());
  for (size_t p = 0; p < a.provenance.size(); ++p) {
    const map::Provenance& x = a.provenance[p];
    const map::Provenance& y = b.provenance[p];
    REQUIRE(x.tool == y.tool);
    REQUIRE(x.tool_version == y.tool_version);
    REQUIRE(x.created_utc == y.created_utc);
    REQUIRE(x.config == y.config);
    REQUIRE(x.inputs.size() == y.inputs.size());
    for (size_t k = 0; k < x.inputs.size(); ++k) {
      REQUIRE(x.inputs[k].role == y.inputs[k].role);
      REQUIRE(x.inputs[k].path == y.inputs[k].path);
      REQUIRE(x.inputs[k].sha256 == y.inputs[k].sha256);
    }
    REQUIRE(x.skipped_frames == y.skipped_frames);
  }
}

}  // namespace mpr::test
