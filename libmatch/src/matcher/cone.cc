#include "mpr/match/matcher/cone.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <functional>
#include <string>
#include <utility>

#include "mpr/map/core/route_map.h"

namespace mpr::match {
namespace {

// First j in [lo, hi] with b <= j - d*v_min (monotone false..true), hi+1 if none.
int64_t FirstAtOrAboveLower(int64_t lo, int64_t hi, int64_t b, int64_t d, double v_min) {
  const double db = static_cast<double>(b);
  const double p = static_cast<double>(d) * v_min;
  int64_t a = lo, e = hi + 1;  // Answer in [a, e].
  while (a < e) {
    const int64_t m = a + (e - a) / 2;
    if (db <= static_cast<double>(m) - p) {
      e = m;
    } else {
      a = m + 1;
    }
  }
  return a;
}

// Last j in [lo, hi] with j - d*v_max <= b (monotone true..false), lo-1 if none.
int64_t LastAtOrBelowUpper(int64_t lo, int64_t hi, int64_t b, int64_t d, double v_max) {
  const double db = static_cast<double>(b);
  const double q = static_cast<double>(d) * v_max;
  int64_t a = lo - 1, e = hi;  // Answer in [a, e].
  while (a < e) {
    const int64_t m = e - (e - a) / 2;
    if (static_cast<double>(m) - q <= db) {
      a = m;
    } else {
      e = m - 1;
    }
  }
  return a;
}

struct Event {
  int64_t pos;
  int32_t channel;
  double delta;  // +vote weight where an interval opens, -vote weight after it closes.
  int32_t open;  // +1 / -1: intervals open at this point.
};

}  // namespace

Status ConeOptions::Validate() const {
  if (n_q < 1 || n_q > map::kMaxWindowQueries) {
    return Status::InvalidArgument("n_q must be in [1, " + std::to_string(map::kMaxWindowQueries) +
                                   "], got " + std::to_string(n_q));
  }
  if (!std::isfinite(v_min) || v_min < 0) {
    return Status::InvalidArgument("v_min must be finite and >= 0, got " + std::to_string(v_min));
  }
  if (!std::isfinite(v_max) || v_max < v_min) {
    return Status::InvalidArgument("v_max must be finite and >= v_min (" + std::to_string(v_min) +
                                   "), got " + std::to_string(v_max));
  }
  if (weights.empty()) return Status::InvalidArgument("weights: at least one channel is needed");
  double sum = 0;
  for (size_t c = 0; c < weights.size(); ++c) {
    if (!std::isfinite(weights[c]) || weights[c] < 0) {
      return Status::InvalidArgument("weights[" + std::to_string(c) +
                                     "] must be finite and >= 0, got " +
                                     std::to_string(weights[c]));
    }
    sum += weights[c];
  }
  if (!(sum > 0)) return Status::InvalidArgument("weights: the sum of the weights must be > 0");
  if (num_frames < 1) {
    return Status::InvalidArgument("num_frames must be >= 1, got " + std::to_string(num_frames));
  }
  if (segment_starts.empty() || segment_starts[0] != 0) {
    return Status::InvalidArgument("segment_starts must start with 0");
  }
  for (size_t s = 1; s < segment_starts.size(); ++s) {
    if (segment_starts[s] <= segment_starts[s - 1] || segment_starts[s] >= num_frames) {
      return Status::InvalidArgument("segment_starts[" + std::to_string(s) +
                                     "] must be increasing and < num_frames, got " +
                                     std::to_string(segment_starts[s]));
    }
  }
  return Status::Ok();
}

ConeScorer::ConeScorer(ConeOptions options) : options_(std::move(options)) {
  for (double w : options_.weights) weight_sum_ += w;
  history_.assign(options_.weights.size(), std::vector<int64_t>(options_.n_q, kNoMatch));
  confidence_.assign(options_.weights.size(), std::vector<double>(options_.n_q, 1.0));
}

Result<ConeScorer> ConeScorer::Create(ConeOptions options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  return ConeScorer(std::move(options));
}

void ConeScorer::Reset() {
  count_ = 0;
  for (auto& h : history_) std::fill(h.begin(), h.end(), kNoMatch);
}

Status ConeScorer::Push(const std::vector<int64_t>& best, const std::vector<double>* confidence) {
  if (best.size() != history_.size()) {
    return Status::InvalidArgument("cone scorer: expected " + std::to_string(history_.size()) +
                                   " best matches, got " + std::to_string(best.size()));
  }
  if (confidence != nullptr) {
    if (confidence->size() != best.size()) {
      return Status::InvalidArgument("cone scorer: expected " + std::to_string(best.size()) +
                                     " confidences, got " + std::to_string(confidence->size()));
    }
    for (size_t c = 0; c < confidence->size(); ++c) {
      const double q = (*confidence)[c];
      if (!(q >= 0 && q <= 1)) {
        return Status::InvalidArgument("cone scorer: confidence of channel " + std::to_string(c) +
                                       " is " + std::to_string(q) + ", outside [0, 1]");
      }
    }
  }
  for (size_t c = 0; c < best.size(); ++c) {
    if (best[c] != kNoMatch && (best[c] < 0 || best[c] >= options_.num_frames)) {
      return Status::InvalidArgument("cone scorer: best match of channel " + std::to_string(c) +
                                     " is " + std::to_string(best[c]) + ", outside [0, " +
                                     std::to_string(options_.num_frames) + ")");
    }
  }
  const int64_t slot = count_ % options_.n_q;
  for (size_t c = 0; c < best.size(); ++c) {
    history_[c][slot] = best[c];
    confidence_[c][slot] = confidence ? (*confidence)[c] : 1.0;
  }
  ++count_;
  return Status::Ok();
}

int64_t ConeScorer::window_length() const { return std::min<int64_t>(options_.n_q, count_); }

int32_t ConeScorer::SegmentOf(int64_t frame) const {
  const auto& st = options_.segment_starts;
  return static_cast<int32_t>(std::upper_bound(st.begin(), st.end(), frame) - st.begin() - 1);
}

std::vector<ScoreRun> ConeScorer::ScoreRuns() const { return DirectionRuns(false); }

std::vector<ScoreRun> ConeScorer::ReverseScoreRuns() const { return DirectionRuns(true); }

double ConeScorer::ReverseBestNear(int64_t frame, const std::vector<int64_t>* gate) const {
  if (frame < 0 || frame >= options_.num_frames || count_ == 0) return 0.0;
  const int32_t seg = SegmentOf(frame);
  const int64_t span = static_cast<int64_t>(
      std::ceil(2.0 * static_cast<double>(window_length() - 1) * options_.v_max));
  const int64_t lo = frame - span, hi = frame + span;
  std::vector<ScoreRun> runs = ReverseScoreRuns();
  if (gate != nullptr) runs = RestrictRuns(runs, *gate);
  double best = 0.0;
  for (const ScoreRun& r : runs) {
    if (r.segment == seg && r.last >= lo && r.first <= hi) best = std::max(best, r.score);
  }
  return best;
}

std::vector<ScoreRun> ConeScorer::DirectionRuns(bool reverse) const {
  std::vector<ScoreRun> runs;
  const int64_t w = window_length();
  if (w == 0) return runs;
  const int64_t i = count_ - 1;
  const int num_channels = static_cast<int>(history_.size());
  const auto& st = options_.segment_starts;

  std::vector<Event> events;
  events.reserve(2 * num_channels * w);
  for (int c = 0; c < num_channels; ++c) {
    for (int64_t k = i - w + 1; k <= i; ++k) {
      const int64_t b = history_[c][k % options_.n_q];
      if (b == kNoMatch) continue;
      const int64_t d = i - k;
      const int32_t s = SegmentOf(b);
      const int64_t seg_lo = st[s];
      const int64_t seg_hi =
          (s + 1 < static_cast<int32_t>(st.size()) ? st[s + 1] : options_.num_frames) - 1;
      // Reverse: the forward cone over the segment's frames mirrored (f -> seg_lo + seg_hi - f).
      const int64_t mirror = seg_lo + seg_hi;
      const int64_t vb = reverse ? mirror - b : b;
      const int64_t vlo = FirstAtOrAboveLower(seg_lo, seg_hi, vb, d, options_.v_min);
      const int64_t vhi = LastAtOrBelowUpper(seg_lo, seg_hi, vb, d, options_.v_max);
      if (vlo > vhi) continue;
      const int64_t lo = reverse ? mirror - vhi : vlo;
      const int64_t hi = reverse ? mirror - vlo : vhi;
      const double q = confidence_[c][k % options_.n_q];
      events.push_back({lo, c, q, +1});
      events.push_back({hi + 1, c, -q, -1});
    }
  }
  if (events.empty()) return runs;
  std::sort(events.begin(), events.end(),
            [](const Event& a, const Event& b) { return a.pos < b.pos; });

  // Sums of vote weights per channel: counts of votes when every weight is 1 (the paper's
  // cone), sums of multiples of 1/1024 otherwise; exact in double either way.
  std::vector<double> counts(num_channels, 0.0);
  int64_t active = 0;  // Number of open intervals.
  const double wd = static_cast<double>(w);
  size_t e = 0;
  while (e < events.size()) {
    const int64_t pos = events[e].pos;
    for (; e < events.size() && events[e].pos == pos; ++e) {
      counts[events[e].channel] += events[e].delta;
      active += events[e].open;
    }
    if (active == 0 || e == events.size()) continue;
    const int64_t end = events[e].pos - 1;  // Constant counts on [pos, end].
    // Same arithmetic, in the same channel order, as the dense formula S = sum(l*S_c) / sum(l).
    double num = 0.0;
    for (int c = 0; c < num_channels; ++c) {
      num += options_.weights[c] * (counts[c] / wd);
    }
    const double score = num / weight_sum_;
    if (!(score > 0)) continue;  // Only zero-weight channels vote here.
    const int32_t seg = SegmentOf(pos);
    if (!runs.empty() && runs.back().last + 1 == pos && runs.back().segment == seg &&
        runs.back().score == score) {
      runs.back().last = end;
    } else {
      runs.push_back({pos, end, seg, score});
    }
  }
  return runs;
}

ConeDecision ConeScorer::DecideFromRuns(const std::vector<ScoreRun>& runs, int top_k,
                                        int64_t margin_radius_frames) {
  ConeDecision out;
  const ScoreRun* best = nullptr;
  for (const ScoreRun& r : runs) {
    if (best == nullptr || r.score > best->score) best = &r;  // Strict: the lowest j wins ties.
  }
  if (best == nullptr) return out;
  out.best_frame = best->first;
  out.best_score = best->score;
  // The winner's neighbourhood is its whole plateau (every frame of the winning run scores the
  // same and is the same place) widened by the radius on both sides; a run is a rival if any of
  // its frames lies outside it.
  const int64_t ex_lo = best->first - margin_radius_frames;
  const int64_t ex_hi = best->last + margin_radius_frames;
  for (const ScoreRun& r : runs) {
    if (&r == best) continue;
    const bool outside = r.segment != best->segment || r.first < ex_lo || r.last > ex_hi;
    if (outside) out.runner_up_score = std::max(out.runner_up_score, r.score);
  }
  if (top_k > 0) {
    std::vector<const ScoreRun*> order;
    order.reserve(runs.size());
    for (const ScoreRun& r : runs) order.push_back(&r);
    std::sort(order.begin(), order.end(), [](const ScoreRun* a, const ScoreRun* b) {
      return a->score != b->score ? a->score > b->score : a->first < b->first;
    });
    for (const ScoreRun* r : order) {
      for (int64_t j = r->first; j <= r->last && static_cast<int>(out.top.size()) < top_k; ++j) {
        out.top.push_back({j, r->score});
      }
      if (static_cast<int>(out.top.size()) >= top_k) break;
    }
  }
  return out;
}

std::vector<double> ConeScorer::ChannelSupport(int64_t frame) const {
  const int num_channels = static_cast<int>(history_.size());
  std::vector<double> support(static_cast<size_t>(num_channels), 0.0);
  const int64_t w = window_length();
  if (w == 0 || frame < 0 || frame >= options_.num_frames) return support;
  const int64_t i = count_ - 1;
  const int32_t seg = SegmentOf(frame);
  for (int c = 0; c < num_channels; ++c) {
    // The same sum of vote weights as the sweep in ScoreRuns (in the same order of k: exact for
    // multiples of 1/1024), then the same division by w.
    double count = 0.0;
    for (int64_t k = i - w + 1; k <= i; ++k) {
      const int64_t b = history_[c][k % options_.n_q];
      if (b == kNoMatch || SegmentOf(b) != seg) continue;
      if (ConeContains(frame, b, i - k, options_.v_min, options_.v_max))
        count += confidence_[c][k % options_.n_q];
    }
    support[static_cast<size_t>(c)] = count / static_cast<double>(w);
  }
  return support;
}

double ConeScorer::ConsensusScore(int64_t frame) const {
  const std::vector<double> support = ChannelSupport(frame);
  // The supports of the channels that count; the cap is the (m/2+1)-th highest of the m, the
  // support of the channel that completes a strict majority of them.
  std::vector<double> counted;
  for (size_t c = 0; c < support.size(); ++c) {
    if (options_.weights[c] > 0) counted.push_back(support[c]);
  }
  const auto kth = counted.begin() + static_cast<std::ptrdiff_t>(counted.size() / 2);
  if (!counted.empty())
    std::nth_element(counted.begin(), kth, counted.end(), std::greater<double>());
  const double cap = counted.empty() ? 0.0 : *kth;
  double num = 0.0;
  for (size_t c = 0; c < support.size(); ++c) {
    num += options_.weights[c] * std::min(support[c], cap);
  }
  return num / weight_sum_;
}

double ConeScorer::SupportWeight(
    int64_t frame, int64_t tolerance_frames,
    const std::function<bool(int64_t vote, int64_t lo, int64_t hi)>& shows_place) const {
  if (count_ == 0 || frame < 0 || frame >= options_.num_frames) return 0.0;
  const int64_t slot = (count_ - 1) % options_.n_q;
  const int32_t seg = SegmentOf(frame);
  const auto& st = options_.segment_starts;
  const int64_t seg_end = static_cast<size_t>(seg) + 1 < st.size()
                              ? st[static_cast<size_t>(seg) + 1]
                              : options_.num_frames;
  const int64_t lo = std::max(frame - tolerance_frames, st[static_cast<size_t>(seg)]);
  const int64_t hi = std::min(frame + tolerance_frames, seg_end - 1);
  double best = 0.0;
  for (size_t c = 0; c < history_.size(); ++c) {
    const int64_t b = history_[c][slot];
    const double q = confidence_[c][slot];
    if (!(options_.weights[c] > 0) || b == kNoMatch || !(q > best)) continue;
    if ((SegmentOf(b) == seg && std::abs(b - frame) <= tolerance_frames) ||
        (shows_place && shows_place(b, lo, hi))) {
      best = q;
      if (best >= 1.0) break;  // No vote weighs more.
    }
  }
  return best;
}

bool ConeScorer::CurrentSupport(
    int64_t frame, int64_t tolerance_frames,
    const std::function<bool(int64_t vote, int64_t lo, int64_t hi)>& shows_place) const {
  return SupportWeight(frame, tolerance_frames, shows_place) >= kMinSupportVoteWeight;
}

bool ConeScorer::MajorityNear(int64_t frame, int64_t tolerance_frames) const {
  if (count_ == 0 || frame < 0 || frame >= options_.num_frames) return false;
  const int64_t slot = (count_ - 1) % options_.n_q;
  const int32_t seg = SegmentOf(frame);
  int64_t counted = 0, near = 0;
  for (size_t c = 0; c < history_.size(); ++c) {
    if (!(options_.weights[c] > 0)) continue;
    ++counted;
    const int64_t b = history_[c][slot];
    if (b != kNoMatch && SegmentOf(b) == seg && std::abs(b - frame) <= tolerance_frames) ++near;
  }
  return counted > 0 && near >= counted / 2 + 1;
}

int64_t ConeScorer::ReportedPlace(int64_t frame, int64_t tolerance_frames,
                                  const std::vector<int64_t>* gate) const {
  if (count_ == 0 || frame < 1 || frame >= options_.num_frames) return frame;
  const int32_t seg = SegmentOf(frame);
  // frame - 1 then lies in frame's segment: the median of matches in it lies behind frame only
  // if frame is not the segment's first.
  if (gate != nullptr && !std::binary_search(gate->begin(), gate->end(), frame - 1)) return frame;
  const int64_t slot = (count_ - 1) % options_.n_q;
  int64_t counted = 0;
  std::vector<int64_t> near;
  near.reserve(history_.size());
  for (size_t c = 0; c < history_.size(); ++c) {
    if (!(options_.weights[c] > 0)) continue;
    ++counted;
    const int64_t b = history_[c][slot];
    if (b != kNoMatch && SegmentOf(b) == seg && std::abs(b - frame) <= tolerance_frames) {
      near.push_back(b);
    }
  }
  if (counted == 0 || static_cast<int64_t>(near.size()) < counted / 2 + 1) return frame;
  std::sort(near.begin(), near.end());
  const size_t m = near.size();
  // Twice the median, in integers: median <= frame - 1 iff 2 median <= 2 (frame - 1).
  const int64_t twice_median = m % 2 == 1 ? 2 * near[m / 2] : near[m / 2 - 1] + near[m / 2];
  return twice_median <= 2 * (frame - 1) ? frame - 1 : frame;
}

double TrackConfidence(const ConeScorer& scorer, const Track& previous, int64_t frame, double own,
                       int64_t tolerance_frames, Track* next, bool* continued) {
  const ConeOptions& o = scorer.options();
  const int64_t n = o.num_frames;
  const int64_t query = scorer.queries_since_reset();
  const auto positive =
      std::count_if(o.weights.begin(), o.weights.end(), [](double w) { return w > 0; });
  // kNoMatch (-1) lies outside [0, n).
  const bool holds =
      own > 0 && positive >= 2 && previous.frame >= 0 && previous.frame < n && frame >= 0 &&
      frame < n && scorer.SegmentOf(previous.frame) == scorer.SegmentOf(frame) &&
      frame >= previous.frame && static_cast<double>(frame - previous.frame) <= o.v_max &&
      static_cast<double>(frame - previous.source_frame) >=
          o.v_min * static_cast<double>(query - previous.source_query) -
              kTrackProgressSlackFrames &&
      scorer.MajorityNear(frame, tolerance_frames);
  if (continued != nullptr) *continued = holds;
  const bool carried = holds && previous.confidence > own;
  if (next != nullptr) {
    next->frame = frame;
    next->confidence = carried ? previous.confidence : own;
    next->source_frame = carried ? previous.source_frame : frame;
    next->source_query = carried ? previous.source_query : query;
  }
  return carried ? previous.confidence : own;
}

std::vector<ScoreRun> ConeScorer::RestrictRuns(const std::vector<ScoreRun>& runs,
                                               const std::vector<int64_t>& frames) {
  std::vector<ScoreRun> out;
  auto f = frames.begin();
  for (const ScoreRun& r : runs) {
    f = std::lower_bound(f, frames.end(), r.first);
    for (; f != frames.end() && *f <= r.last; ++f) {
      if (!out.empty() && out.back().last + 1 == *f && out.back().segment == r.segment &&
          out.back().score == r.score) {
        out.back().last = *f;
      } else {
        out.push_back({*f, *f, r.segment, r.score});
      }
    }
  }
  return out;
}

ConeDecision ConeScorer::Decide(int top_k, int64_t margin_radius_frames) const {
  return DecideFromRuns(ScoreRuns(), top_k, margin_radius_frames);
}

SinceLost::SinceLost(const ConeScorer& window) : since_(window) { since_.Reset(); }

void SinceLost::Reset() {
  lost_ = false;
  unsupported_ = 0;
  queries_ = 0;
  since_.Reset();
}

Status SinceLost::Push(const std::vector<int64_t>& best, const std::vector<double>* vote_weight) {
  if (!lost_) return Status::Ok();
  MPR_RETURN_IF_ERROR(since_.Push(best, vote_weight));
  if (++queries_ >= since_.options().n_q) lost_ = false;
  return Status::Ok();
}

bool SinceLost::Record(bool supported) {
  unsupported_ = supported ? 0 : unsupported_ + 1;
  if (unsupported_ < kLostAfterUnsupported) return false;
  since_.Reset();
  lost_ = true;
  unsupported_ = 0;
  queries_ = 0;
  return true;
}

}  // namespace mpr::match
