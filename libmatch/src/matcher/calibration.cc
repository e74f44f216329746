#include "mpr/match/matcher/calibration.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "mpr/map/core/text_format.h"

namespace mpr::match {
namespace {

// Confidences are multiples of 1/kConfidenceSteps (exact sums in double).
constexpr double kConfidenceSteps = 1024.0;

// The channel's distance of a match in "lower is closer" form.
double Dissimilarity(const ChannelView& channel, const BestMatch& m) {
  if (m.frame < 0 || !std::isfinite(m.distance)) return map::kNaN;
  return channel.higher_is_closer() ? 1.0 - m.distance : m.distance;
}

// Frames of `from` (nullptr = 0..n-1) that are outside [lo, hi] of segment `seg` and not in
// `also` (sorted; nullptr or empty = none): the frames of other segments that show the same
// places (SamePlaceFrames).
std::vector<int64_t> Outside(const MapView& view, const std::vector<int64_t>* from, int32_t seg,
                             int64_t lo, int64_t hi, const std::vector<int64_t>* also = nullptr) {
  std::vector<int64_t> out;
  const bool any_also = also != nullptr && !also->empty();
  auto keep = [&](int64_t j) {
    if (view.SegmentOf(j) == seg && j >= lo && j <= hi) return false;
    return !any_also || !std::binary_search(also->begin(), also->end(), j);
  };
  if (from) {
    out.reserve(from->size());
    for (int64_t j : *from) {
      if (keep(j)) out.push_back(j);
    }
  } else {
    out.reserve(static_cast<size_t>(view.num_frames()));
    for (int64_t j = 0; j < view.num_frames(); ++j) {
      if (keep(j)) out.push_back(j);
    }
  }
  return out;
}

// Half the longer step from frame j to its positioned neighbours in its own segment, capped
// at `cap` (0 when it has none).
double HalfStep(const MapView& view, int64_t j, double cap) {
  return map::HalfStepM(view.easting_m(), view.northing_m(), view.frame_segments(), j, cap);
}

}  // namespace

std::vector<int64_t> SamePlaceFrames(const MapView& view, int32_t segment, int64_t lo, int64_t hi,
                                     double radius_m) {
  std::vector<int64_t> out;
  if (!(radius_m > 0) || view.num_positioned_frames() < 2 || segment < 0 ||
      static_cast<size_t>(segment) >= view.segments().size()) {
    return out;
  }
  const int64_t first = view.segment_starts()[static_cast<size_t>(segment)];
  const int64_t end = first + view.segments()[static_cast<size_t>(segment)].frame_count;
  lo = std::max(lo, first);
  hi = std::min(hi, end - 1);
  // The places the segment itself shows again (a loop, an out-and-back walk).
  const std::shared_ptr<const map::SegmentRevisits> revisits = view.Revisits(radius_m);
  if (!revisits->empty()) {
    for (int64_t j = lo; j <= hi; ++j) revisits->AppendPartners(j, &out);
  }
  if (view.num_positioned_segments() >= 2) {
    const std::vector<double>& e = view.easting_m();
    const std::vector<double>& n = view.northing_m();
    const double cap = 10.0 * radius_m;
    const double reach = std::min(view.max_half_step_m(), cap);  // Of any frame g.
    for (int64_t j = lo; j <= hi; ++j) {
      const size_t k = static_cast<size_t>(j);
      if (!std::isfinite(e[k]) || !std::isfinite(n[k])) continue;
      const double hj = HalfStep(view, j, cap);
      for (int64_t g : view.FramesWithin(e[k], n[k], radius_m + std::max(hj, reach))) {
        if (view.SegmentOf(g) == segment) continue;
        const size_t m = static_cast<size_t>(g);
        const double d = std::hypot(e[m] - e[k], n[m] - n[k]);
        if (d <= radius_m + std::max(hj, HalfStep(view, g, cap))) out.push_back(g);
      }
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

namespace {

// Whether the ascending range [first, last) holds one of [lo, hi].
template <typename It>
bool AnyInRange(It first, It last, int64_t lo, int64_t hi) {
  const It it = std::lower_bound(first, last, lo);
  return it != last && *it <= hi;
}

}  // namespace

bool AnyIn(const std::vector<int64_t>& twins, int64_t lo, int64_t hi) {
  return AnyInRange(twins.begin(), twins.end(), lo, hi);
}

SamePlaceTable SamePlaceTable::Build(const MapView& view, double radius_m,
                                     std::vector<int64_t> frames) {
  SamePlaceTable t;
  frames.erase(std::remove_if(frames.begin(), frames.end(),
                              [&](int64_t f) { return f < 0 || f >= view.num_frames(); }),
               frames.end());
  std::sort(frames.begin(), frames.end());
  frames.erase(std::unique(frames.begin(), frames.end()), frames.end());
  t.frames_ = std::move(frames);
  t.offsets_.reserve(t.frames_.size() + 1);
  t.offsets_.push_back(0);
  for (const int64_t f : t.frames_) {
    const std::vector<int64_t> row = SamePlaceFrames(view, view.SegmentOf(f), f, f, radius_m);
    t.twins_.insert(t.twins_.end(), row.begin(), row.end());
    t.offsets_.push_back(static_cast<int64_t>(t.twins_.size()));
  }
  return t;
}

bool SamePlaceTable::Covers(int64_t frame) const {
  return std::binary_search(frames_.begin(), frames_.end(), frame);
}

bool SamePlaceTable::ShowsPlaceIn(int64_t frame, int64_t lo, int64_t hi) const {
  const auto at = std::lower_bound(frames_.begin(), frames_.end(), frame);
  if (at == frames_.end() || *at != frame) return false;
  const size_t k = static_cast<size_t>(at - frames_.begin());
  return AnyInRange(twins_.begin() + offsets_[k], twins_.begin() + offsets_[k + 1], lo, hi);
}

Status CalibrationOptions::Validate() const {
  // Bounded, so that no index arithmetic on them can overflow (and no loop over gate sizes run
  // away): far beyond any route's frames.
  const int64_t max = map::kMaxCalibrationFrames;
  auto in_range = [&](const char* name, int64_t v, int64_t lo, int64_t hi) {
    return v >= lo && v <= hi
               ? Status::Ok()
               : Status::InvalidArgument(std::string("calibration ") + name + " = " +
                                         std::to_string(v) + " must be in [" + std::to_string(lo) +
                                         ", " + std::to_string(hi) + "]");
  };
  MPR_RETURN_IF_ERROR(in_range("walk_length", walk_length, 1, max));
  MPR_RETURN_IF_ERROR(in_range("exclusion_radius_frames", exclusion_radius_frames, 0, max));
  MPR_RETURN_IF_ERROR(in_range("rival_radius_frames", rival_radius_frames, 0, max));
  MPR_RETURN_IF_ERROR(in_range("max_pseudo_queries", max_pseudo_queries, 1, 10 * max));
  MPR_RETURN_IF_ERROR(in_range("gate_band_frames", gate_band_frames, 1, max));
  MPR_RETURN_IF_ERROR(in_range("max_gate_frames", max_gate_frames, 1, 4096));
  if (!(std::isfinite(same_place_radius_m) && same_place_radius_m >= 0)) {
    return Status::InvalidArgument("calibration same_place_radius_m = " +
                                   map::Num(same_place_radius_m) + " must be finite and >= 0");
  }
  return Status::Ok();
}

std::vector<float> SortedRatios(const ChannelCalibration& channel) {
  std::vector<float> out;
  for (size_t k = 0; k < channel.ratio.size(); ++k)
    if (k < channel.best.size() && channel.best[k] != kNoMatch) out.push_back(channel.ratio[k]);
  std::sort(out.begin(), out.end());
  return out;
}

int64_t MaxWindow(const CalibrationOptions& options) {
  return std::max<int64_t>(
      0, std::min<int64_t>(options.exclusion_radius_frames - options.rival_radius_frames,
                           options.walk_length));
}

CalibrationOptions ForWindow(CalibrationOptions options, int n_q) {
  if (MaxWindow(options) >= n_q) return options;
  options.exclusion_radius_frames = std::max<int64_t>(options.exclusion_radius_frames,
                                                      int64_t{n_q} + options.rival_radius_frames);
  // As the defaults' walks of 40 for windows of 10: each walk gives 3 n_q + 1 full windows;
  // at most the pseudo-query budget (one walk), and never shorter than the window.
  const int64_t walk = std::min<int64_t>(int64_t{4} * n_q, options.max_pseudo_queries);
  options.walk_length =
      static_cast<int>(std::max<int64_t>({int64_t{options.walk_length}, walk, int64_t{n_q}}));
  return options;
}

namespace {
const ChannelCalibration* FindChannel(const std::vector<ChannelCalibration>& channels,
                                      const std::string& channel) {
  for (const ChannelCalibration& c : channels) {
    if (c.channel == channel) return &c;
  }
  return nullptr;
}
}  // namespace

const ChannelCalibration* Calibration::Find(const std::string& channel) const {
  return FindChannel(channels, channel);
}

const ChannelCalibration* GateNull::Find(const std::string& channel) const {
  return FindChannel(channels, channel);
}

int Calibration::GateNullIndex(int64_t gate_size) const {
  if (gate_size <= 0 || gate_size > options.max_gate_frames) return -1;
  for (size_t g = 0; g < gate_nulls.size(); ++g) {
    if (gate_nulls[g].gate_frames >= gate_size) return static_cast<int>(g);
  }
  return -1;
}

bool BandIsFull(int64_t first, int64_t end, int64_t best, int64_t rival_radius, int64_t band) {
  if (best < first || best >= end) return false;
  const int64_t near =
      std::min(end - 1, best + rival_radius) - std::max(first, best - rival_radius) + 1;
  return (end - first) - near >= 2 * band;
}

int Calibration::GateNullFor(const std::vector<int64_t>& gate,
                             const std::vector<int64_t>& segment_starts, int64_t num_frames) const {
  const int g = GateNullIndex(static_cast<int64_t>(gate.size()));
  if (g < 0) return -1;
  for (int64_t j : gate) {
    // The segment of j: the last start <= j.
    const auto it = std::upper_bound(segment_starts.begin(), segment_starts.end(), j);
    if (it == segment_starts.begin()) return -1;
    const int64_t first = *(it - 1);
    const int64_t end = it == segment_starts.end() ? num_frames : *it;
    if (!BandIsFull(first, end, j, options.rival_radius_frames, options.gate_band_frames)) {
      return -1;
    }
  }
  return g;
}

std::vector<int64_t> BandFrames(const MapView& view, int64_t best, int64_t rival_radius,
                                int64_t band, int64_t exclude_center, int64_t exclude_radius) {
  std::vector<int64_t> out;
  if (best < 0 || best >= view.num_frames()) return out;
  const int32_t seg = view.SegmentOf(best);
  const map::Segment& s = view.segments()[static_cast<size_t>(seg)];
  const int64_t first = s.first_frame, end = s.first_frame + s.frame_count;
  const int32_t exclude_seg = exclude_center >= 0 ? view.SegmentOf(exclude_center) : -1;
  const size_t want = static_cast<size_t>(2 * band);
  auto take = [&](int64_t j) {
    if (out.size() >= want || j < first || j >= end) return;
    if (seg == exclude_seg && std::abs(j - exclude_center) <= exclude_radius) return;
    out.push_back(j);
  };
  // Nearest first, the earlier frame before the later one at the same offset.
  for (int64_t d = rival_radius + 1; out.size() < want && (best - d >= first || best + d < end);
       ++d) {
    take(best - d);
    take(best + d);
  }
  std::sort(out.begin(), out.end());
  return out;
}

namespace {

// The pseudo-gate of size k for pseudo-query p: k consecutive frames of p's segment just
// outside its exclusion, ahead of it if they fit, else behind it; empty when neither side holds
// k frames (a shorter run would be a more lenient null than the gate it stands for).
std::vector<int64_t> PseudoGate(const MapView& view, int64_t p, int64_t exclusion, int64_t k) {
  const map::Segment& s = view.segments()[static_cast<size_t>(view.SegmentOf(p))];
  const int64_t first = s.first_frame, end = s.first_frame + s.frame_count;
  int64_t lo = -1;
  if (p + exclusion + k < end) {
    lo = p + exclusion + 1;
  } else if (p - exclusion - k >= first) {
    lo = p - exclusion - k;
  }
  std::vector<int64_t> g;
  for (int64_t j = lo; lo >= 0 && j < lo + k; ++j) g.push_back(j);
  return g;
}

}  // namespace

Status AddGateNulls(const MapView& view, const std::vector<std::string>& channels,
                    Calibration* cal) {
  MPR_RETURN_IF_ERROR(cal->options.Validate());
  cal->gate_nulls.clear();
  std::vector<int64_t> sizes;
  for (int64_t k = 1; k < cal->options.max_gate_frames; k *= 2) sizes.push_back(k);
  sizes.push_back(cal->options.max_gate_frames);
  const int64_t excl = cal->options.exclusion_radius_frames;
  const int64_t radius = cal->options.rival_radius_frames;
  for (int64_t k : sizes) {
    GateNull g;
    g.gate_frames = k;
    g.gate.reserve(cal->frame.size());
    size_t usable = 0;
    for (int64_t p : cal->frame) {
      g.gate.push_back(PseudoGate(view, p, excl, k));
      usable += g.gate.back().empty() ? 0 : 1;
    }
    // No segment holds a pseudo-gate this large (nor any larger one): such gates keep the
    // whole-map null.
    if (usable == 0) break;
    const size_t want_band = static_cast<size_t>(2 * cal->options.gate_band_frames);
    for (const std::string& name : channels) {
      const ChannelView* cv = view.FindChannel(name);
      if (cv == nullptr) return Status::NotFound("calibration: no channel " + map::Quote(name));
      ChannelCalibration cc;
      cc.channel = cv->name();
      for (size_t i = 0; i < cal->frame.size(); ++i) {
        const int64_t p = cal->frame[i];
        BestMatch best;
        double r = 1.0;
        if (!g.gate[i].empty()) {
          const Descriptor q = cv->Row(p);
          MPR_ASSIGN_OR_RETURN(best, cv->FindBest(q, &g.gate[i]));
          if (best.frame >= 0) {
            const std::vector<int64_t> band =
                BandFrames(view, best.frame, radius, cal->options.gate_band_frames, p, excl);
            if (band.size() < want_band) {
              g.gate[i].clear();  // A short band: the pseudo-query abstains in every channel.
            } else {
              MPR_ASSIGN_OR_RETURN(r, BandContrast(*cv, q, best, band));
            }
          }
        }
        cc.best.push_back(best.frame);
        cc.ratio.push_back(static_cast<float>(r));
      }
      g.channels.push_back(std::move(cc));
    }
    // Abstaining pseudo-queries (no pseudo-gate, or a short band in some channel) vote in no
    // channel and are in no channel's null ratios.
    usable = 0;
    for (size_t i = 0; i < cal->frame.size(); ++i) {
      const bool ok = !g.gate[i].empty();
      usable += ok ? 1 : 0;
      for (ChannelCalibration& cc : g.channels) {
        if (!ok) {
          cc.best[i] = kNoMatch;
          cc.ratio[i] = 1.0f;
        } else if (cc.best[i] != kNoMatch) {  // BoW may share no word with the pseudo-gate.
          cc.sorted.push_back(cc.ratio[i]);
        }
      }
    }
    if (usable == 0) break;
    for (ChannelCalibration& cc : g.channels) std::sort(cc.sorted.begin(), cc.sorted.end());
    cal->gate_nulls.push_back(std::move(g));
  }
  return Status::Ok();
}

std::string SampleChoice::Id() const {
  return std::string(stored ? "stored" : "drawn") +
         " walk_length=" + std::to_string(options.walk_length) +
         " exclusion_radius_frames=" + std::to_string(options.exclusion_radius_frames) +
         " rival_radius_frames=" + std::to_string(options.rival_radius_frames) +
         " max_pseudo_queries=" + std::to_string(options.max_pseudo_queries) +
         // By frames alone (0), as the ids of samples drawn before the same-place rule read.
         // Since schema 1.5 the rule joins revisits within a segment too: matches recorded
         // before weigh a loop's places otherwise.
         (options.same_place_radius_m > 0
              ? " same_place_radius_m=" + map::Num(options.same_place_radius_m) +
                    " same_place_loops=1"
              : std::string()) +
         // The small-gate statistic: matches recorded with the band ratio weigh otherwise.
         " gate_statistic=band_contrast";
}

SampleChoice ChooseSample(const MapView& view, const std::vector<std::string>& channels,
                          const CalibrationOptions& options, int n_q) {
  std::shared_ptr<const Calibration> stored = view.calibration();
  bool complete = stored != nullptr;
  for (const std::string& c : channels) complete = complete && stored->Find(c) != nullptr;
  const int64_t stored_max = complete ? MaxWindow(stored->options) : 0;
  SampleChoice s;
  if (complete && stored_max >= n_q) {
    s.stored = true;
    s.options = stored->options;
    s.n_q_min = 1;
    s.n_q_max = stored_max;
  } else if (MaxWindow(options) >= n_q) {
    s.options = options;
    s.n_q_min = complete ? stored_max + 1 : 1;  // Below it the stored sample is chosen.
    s.n_q_max = MaxWindow(options);
  } else {
    // Raised for this very window: a neighbouring one raises it otherwise.
    s.options = ForWindow(options, n_q);
    s.n_q_min = s.n_q_max = n_q;
  }
  return s;
}

Result<std::shared_ptr<const Calibration>> ResolveCalibration(
    const MapView& view, const std::vector<std::string>& channels,
    const CalibrationOptions& options, int n_q, SampleChoice* chosen) {
  const SampleChoice choice = ChooseSample(view, channels, options, n_q);
  if (chosen != nullptr) *chosen = choice;
  std::shared_ptr<const Calibration> stored = view.calibration();
  Calibration cal;
  if (choice.stored) {
    cal = *stored;
    // The stored sample fixes how it was drawn; the gate options are not stored.
    cal.options.gate_band_frames = options.gate_band_frames;
    cal.options.max_gate_frames = options.max_gate_frames;
  } else {
    MPR_ASSIGN_OR_RETURN(cal, ComputeCalibration(view, channels, choice.options));
  }
  // Every channel the sample holds and the view can search (a stored sample may cover
  // channels of weight 0, which the null tables still list).
  std::vector<std::string> names;
  for (const ChannelCalibration& c : cal.channels) {
    if (view.FindChannel(c.channel) != nullptr) names.push_back(c.channel);
  }
  MPR_RETURN_IF_ERROR(AddGateNulls(view, names, &cal));
  const double radius = cal.options.same_place_radius_m;
  cal.places_shown_twice = radius > 0 && view.num_positioned_frames() >= 2 &&
                           (view.num_positioned_segments() >= 2 || !view.Revisits(radius)->empty());
  return std::shared_ptr<const Calibration>(std::make_shared<Calibration>(std::move(cal)));
}

Result<double> DistinctivenessRatio(const MapView& view, const ChannelView& channel,
                                    const Descriptor& query, const BestMatch& best,
                                    const std::vector<int64_t>* candidates,
                                    int64_t rival_radius_frames, bool widen,
                                    double same_place_radius_m) {
  const double d1 = Dissimilarity(channel, best);
  if (!std::isfinite(d1)) return 1.0;
  const int32_t seg = view.SegmentOf(best.frame);
  const int64_t lo = best.frame - rival_radius_frames, hi = best.frame + rival_radius_frames;
  // The best match's place in the other segments that show it is no rival either.
  const std::vector<int64_t> twins = SamePlaceFrames(view, seg, lo, hi, same_place_radius_m);
  std::vector<int64_t> rivals = Outside(view, candidates, seg, lo, hi, &twins);
  if (rivals.empty() && candidates != nullptr && widen)
    rivals = Outside(view, nullptr, seg, lo, hi, &twins);
  if (rivals.empty()) return 1.0;
  MPR_ASSIGN_OR_RETURN(BestMatch rival, channel.FindBest(query, &rivals));
  if (channel.higher_is_closer()) {
    // Similarities: the rival's share of the best one's (a rival sharing no word scores 0).
    const double s1 = best.distance;
    const double s2 = rival.frame >= 0 && std::isfinite(rival.distance) ? rival.distance : 0.0;
    if (!(s1 > 0)) return 1.0;
    return std::clamp(s2 / s1, 0.0, 1.0);
  }
  const double d2 = Dissimilarity(channel, rival);
  if (!(std::isfinite(d2) && d2 > 0)) return 1.0;
  return std::clamp(d1 / d2, 0.0, 1.0);
}

Result<double> BandContrast(const ChannelView& channel, const Descriptor& query,
                            const BestMatch& best, const std::vector<int64_t>& band) {
  if (best.frame < 0 || !std::isfinite(best.distance) || band.empty()) return 1.0;
  MPR_ASSIGN_OR_RETURN(std::vector<double> d, channel.Distances(query, band));
  double mean = 0.0;
  for (double v : d) mean += v;
  mean /= static_cast<double>(d.size());
  double sq = 0.0;
  for (double v : d) sq += (v - mean) * (v - mean);
  const double sd = std::sqrt(sq / static_cast<double>(d.size()));
  if (!std::isfinite(sd)) return 1.0;  // A NaN or infinite band distance: no evidence.
  // How much closer than the band's mean the best match is; differences within rounding of
  // the values are none (identical rows give a mean a few ulps off and an sd near 1e-16).
  const double closer = channel.higher_is_closer() ? best.distance - mean : mean - best.distance;
  const double tolerance = 1e-9 * std::max({std::fabs(mean), std::fabs(best.distance),
                                            std::numeric_limits<double>::min()});
  if (!(closer > tolerance)) return 1.0;  // No better than the band's average.
  if (!(sd > tolerance)) return 0.0;      // Better than a band without spread: z -> infinity.
  return 1.0 / (1.0 + closer / sd);
}

double ChannelConfidence(const ChannelCalibration& null, double ratio) {
  if (null.sorted.empty() || !std::isfinite(ratio)) return 0.0;
  // Null ratios strictly above `ratio`.
  const auto above = null.sorted.end() - std::upper_bound(null.sorted.begin(), null.sorted.end(),
                                                          static_cast<float>(ratio));
  const double q = static_cast<double>(above) / static_cast<double>(null.sorted.size());
  return std::floor(q * kConfidenceSteps) / kConfidenceSteps;
}

Result<Calibration> ComputeCalibration(const MapView& view,
                                       const std::vector<std::string>& channels,
                                       const CalibrationOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  Calibration cal;
  cal.options = options;
  // Walks: consecutive runs of walk_length frames inside each segment (not overlapping),
  // evenly spread when there are more than the budget allows. NullScores slides every window
  // length along each walk, so a walk of L frames gives L - n_q + 1 full windows.
  std::vector<std::pair<int64_t, int64_t>> walks;  // [first, last]
  for (size_t s = 0; s < view.segments().size(); ++s) {
    const int64_t first = view.segments()[s].first_frame;
    const int64_t end = first + view.segments()[s].frame_count;
    for (int64_t a = first; a < end; a += options.walk_length) {
      walks.emplace_back(a, std::min<int64_t>(end, a + options.walk_length) - 1);
    }
  }
  const int64_t max_walks =
      std::max<int64_t>(1, options.max_pseudo_queries / std::max(1, options.walk_length));
  std::vector<std::pair<int64_t, int64_t>> chosen;
  if (static_cast<int64_t>(walks.size()) <= max_walks) {
    chosen = walks;
  } else {
    for (int64_t w = 0; w < max_walks; ++w) {
      chosen.push_back(
          walks[static_cast<size_t>(w * static_cast<int64_t>(walks.size()) / max_walks)]);
    }
  }
  for (const auto& [a, b] : chosen) {
    for (int64_t j = a; j <= b; ++j) {
      cal.frame.push_back(j);
      cal.walk_start.push_back(j == a ? 1 : 0);
    }
  }
  // The frames of other segments that show each pseudo-query's places, once for every channel.
  std::vector<std::vector<int64_t>> twins;
  twins.reserve(cal.frame.size());
  for (const int64_t j : cal.frame) {
    twins.push_back(SamePlaceFrames(view, view.SegmentOf(j), j - options.exclusion_radius_frames,
                                    j + options.exclusion_radius_frames,
                                    options.same_place_radius_m));
  }
  for (const std::string& name : channels) {
    const ChannelView* cv = view.FindChannel(name);
    if (cv == nullptr) return Status::NotFound("calibration: no channel " + map::Quote(name));
    ChannelCalibration cc;
    cc.channel = cv->name();
    size_t index = 0;
    for (const auto& [a, b] : chosen) {
      const int32_t seg = view.SegmentOf(a);
      for (int64_t j = a; j <= b; ++j, ++index) {
        // The pseudo-query's own place and its surroundings are "not in the map" for it, in
        // its segment and in every other segment that shows them.
        const int64_t lo = j - options.exclusion_radius_frames;
        const int64_t hi = j + options.exclusion_radius_frames;
        const std::vector<int64_t> candidates = Outside(view, nullptr, seg, lo, hi, &twins[index]);
        const Descriptor q = cv->Row(j);
        BestMatch best;
        if (!candidates.empty()) {
          MPR_ASSIGN_OR_RETURN(best, cv->FindBest(q, &candidates));
        }
        double r = 1.0;
        if (best.frame >= 0) {
          MPR_ASSIGN_OR_RETURN(
              r, DistinctivenessRatio(view, *cv, q, best, &candidates, options.rival_radius_frames,
                                      false, options.same_place_radius_m));
        }
        cc.best.push_back(best.frame);
        cc.ratio.push_back(static_cast<float>(r));
      }
    }
    cc.sorted = SortedRatios(cc);
    cal.channels.push_back(std::move(cc));
  }
  return cal;
}

Result<std::vector<std::vector<double>>> NullScores(const Calibration& calibration,
                                                    const std::vector<std::string>& channels,
                                                    const ConeOptions& cone, const GateNull* gate) {
  std::vector<const ChannelCalibration*> cc;
  for (size_t i = 0; i < channels.size(); ++i) {
    const std::string& c = channels[i];
    const ChannelCalibration* f = gate ? gate->Find(c) : calibration.Find(c);
    // A channel of weight 0 never counts: it may lack a sample and then abstains.
    if (f == nullptr && i < cone.weights.size() && !(cone.weights[i] > 0)) {
      cc.push_back(nullptr);
      continue;
    }
    if (f == nullptr) {
      return Status::NotFound("calibration: the map's null sample has no channel " + map::Quote(c));
    }
    cc.push_back(f);
  }
  MPR_ASSIGN_OR_RETURN(ConeScorer scorer, ConeScorer::Create(cone));
  const int nq = cone.n_q;
  std::vector<std::vector<double>> out(static_cast<size_t>(nq));
  const size_t m = calibration.frame.size();
  // Each pseudo-query's vote weight per channel, computed once (every window reuses it).
  std::vector<std::vector<double>> weight(calibration.frame.size(), std::vector<double>(cc.size()));
  for (size_t k = 0; k < calibration.frame.size(); ++k) {
    for (size_t c = 0; c < cc.size(); ++c)
      weight[k][c] = cc[c] ? ChannelConfidence(*cc[c], cc[c]->ratio[k]) : 0.0;
  }
  std::vector<int64_t> best(cc.size());
  // A window counts only if every pseudo-query in it could vote: whole-map null, one with a
  // best match in some channel (a pseudo-query whose exclusion leaves no candidate, on a
  // segment shorter than the exclusion, is no sample of an off-map place: its empty votes
  // would make every real score look convincing); gate null, one with a pseudo-gate (a real
  // gated walk has no abstaining members). last_without[p] = the latest abstainer <= p.
  auto abstains = [&](size_t p) {
    if (gate != nullptr) return gate->gate[p].empty();
    for (size_t c = 0; c < cc.size(); ++c) {
      const bool counts = c < cone.weights.size() && cone.weights[c] > 0;
      if (cc[c] != nullptr && counts && cc[c]->best[p] != kNoMatch) return false;
    }
    return true;
  };
  std::vector<int64_t> last_without(m, -1);
  for (size_t p = 0; p < m; ++p) {
    last_without[p] = abstains(p) ? static_cast<int64_t>(p) : (p > 0 ? last_without[p - 1] : -1);
  }
  // Every pseudo-query position p and window length w: the cone restarted at p-w+1 (inside
  // p's walk), so each window length gets a sample from every position of every walk.
  size_t walk_begin = 0;
  for (size_t p = 0; p < m; ++p) {
    if (calibration.walk_start[p]) walk_begin = p;
    for (int w = 1; w <= nq && p + 1 >= walk_begin + static_cast<size_t>(w); ++w) {
      const size_t k0 = p + 1 - static_cast<size_t>(w);
      if (last_without[p] >= static_cast<int64_t>(k0)) continue;
      scorer.Reset();
      for (size_t k = k0; k <= p; ++k) {
        for (size_t c = 0; c < cc.size(); ++c) best[c] = cc[c] ? cc[c]->best[k] : kNoMatch;
        MPR_RETURN_IF_ERROR(scorer.Push(best, &weight[k]));
      }
      const ConeDecision d =
          gate ? ConeScorer::DecideFromRuns(
                     ConeScorer::RestrictRuns(scorer.ScoreRuns(), gate->gate[p]), 0, 0)
               : scorer.Decide(0, 0);
      out[static_cast<size_t>(w - 1)].push_back(scorer.ConsensusScore(d.best_frame));
    }
  }
  for (auto& v : out) std::sort(v.begin(), v.end());
  return out;
}

Result<map::CalibrationData> CalibrateRouteMap(const map::RouteMap& map,
                                               const CalibrationOptions& options) {
  map::RouteMap copy = map;
  copy.calibration = {};
  MPR_ASSIGN_OR_RETURN(std::shared_ptr<const MapView> view,
                       MapView::FromRouteMap(std::move(copy), {}, "map being calibrated"));
  MPR_ASSIGN_OR_RETURN(Calibration c, ComputeCalibration(*view, view->ChannelNames(), options));
  return ToCalibrationData(c);
}

map::CalibrationData ToCalibrationData(const Calibration& c) {
  map::CalibrationData d;
  d.walk_length = c.options.walk_length;
  d.exclusion_radius_frames = c.options.exclusion_radius_frames;
  d.rival_radius_frames = c.options.rival_radius_frames;
  d.max_pseudo_queries = c.options.max_pseudo_queries;
  d.exclusion = "frame";
  d.same_place_radius_m = c.options.same_place_radius_m;
  d.same_place_loops = true;  // SamePlaceFrames joins revisits within a segment too.
  d.frame = c.frame;
  d.walk_start = c.walk_start;
  for (const ChannelCalibration& cc : c.channels)
    d.channels.push_back({cc.channel, cc.best, cc.ratio});
  return d;
}

Calibration FromCalibrationData(const map::CalibrationData& d) {
  Calibration c;
  c.options.walk_length = d.walk_length;
  c.options.exclusion_radius_frames = d.exclusion_radius_frames;
  c.options.rival_radius_frames = d.rival_radius_frames;
  c.options.max_pseudo_queries = d.max_pseudo_queries;
  // A sample drawn by frames alone ("frame") knew no same-place rule.
  c.options.same_place_radius_m = d.same_place_radius_m.value_or(0.0);
  c.frame = d.frame;
  c.walk_start = d.walk_start;
  for (const map::CalibrationChannelData& cd : d.channels) {
    ChannelCalibration cc;
    auto canonical = CanonicalChannelName(cd.channel);
    cc.channel = canonical.ok() ? *canonical : cd.channel;
    cc.best = cd.best;
    cc.ratio = cd.ratio;
    cc.sorted = SortedRatios(cc);
    c.channels.push_back(std::move(cc));
  }
  return c;
}

Result<NullTables> ComputeNullTables(const Calibration& calibration,
                                     const std::vector<std::string>& channels,
                                     const ConeOptions& cone, const std::vector<bool>* needed) {
  NullTables t;
  MPR_ASSIGN_OR_RETURN(t.ungated, NullScores(calibration, channels, cone));
  t.gated.resize(calibration.gate_nulls.size());
  for (size_t g = 0; g < calibration.gate_nulls.size(); ++g) {
    if (needed != nullptr && !(g < needed->size() && (*needed)[g])) continue;
    MPR_ASSIGN_OR_RETURN(t.gated[g],
                         NullScores(calibration, channels, cone, &calibration.gate_nulls[g]));
  }
  return t;
}

const std::vector<double>& NullTables::For(int gate_index, int64_t w) const {
  static const std::vector<double> kNone;
  const auto& table = gate_index >= 0 && static_cast<size_t>(gate_index) < gated.size()
                          ? gated[static_cast<size_t>(gate_index)]
                          : ungated;
  if (w < 1 || static_cast<size_t>(w) > table.size()) return kNone;
  return table[static_cast<size_t>(w - 1)];
}

double ScoreConfidence(const std::vector<double>& sorted_null, double score) {
  if (sorted_null.empty()) return 0.0;
  const auto below =
      std::lower_bound(sorted_null.begin(), sorted_null.end(), score) - sorted_null.begin();
  return static_cast<double>(below) / static_cast<double>(sorted_null.size() + 1);
}

double CapSinceLost(const SinceLost& since_lost, const NullTables& nulls, int gate_index,
                    int64_t frame, double confidence) {
  if (since_lost.queries() <= 0 || !(confidence > 0)) return confidence;
  const ConeScorer& since = since_lost.window();
  return std::min(confidence, ScoreConfidence(nulls.For(gate_index, since.window_length()),
                                              since.ConsensusScore(frame)));
}

std::optional<double> PassingBar(const std::vector<double>& sorted_null, double threshold) {
  const size_t n = sorted_null.size();
  if (n == 0 || !std::isfinite(threshold)) return std::nullopt;
  const double denominator = static_cast<double>(n + 1);
  auto passes = [&](size_t b) { return static_cast<double>(b) / denominator > threshold; };
  // Start just below t (n + 1) and step to the least passing count (rounding may put the
  // product a hair off the integer).
  const double guess = std::floor(std::max(0.0, threshold) * denominator);
  size_t b = guess > 1.0 ? static_cast<size_t>(guess) - 1 : 0;
  while (b > 0 && passes(b - 1)) --b;
  while (b <= n && !passes(b)) ++b;
  if (b > n) return std::nullopt;
  if (b == 0) return -std::numeric_limits<double>::infinity();  // threshold < 0: any score.
  return sorted_null[b - 1];
}

}  // namespace mpr::match
