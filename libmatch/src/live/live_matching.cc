// RunLiveMatching (live_input.h).
#include <cmath>

#include "mpr/map/core/text_format.h"
#include "mpr/match/live/live_input.h"
#include "mpr/match/matcher/map_view.h"

namespace mpr::match {

Status LiveMatchOptions::Validate() const {
  if (!(max_fix_age_s > 0) || !std::isfinite(max_fix_age_s)) {
    return Status::InvalidArgument("max_fix_age_s = " + map::Num(max_fix_age_s) +
                                   " is not finite > 0");
  }
  return Status::Ok();
}

Status RunLiveMatching(Matcher& matcher, FrameSource& frames, FixSource* fixes,
                       const LiveMatchOptions& options,
                       const std::function<bool(const LiveResult&)>& on_result,
                       const std::function<void(const std::string&)>& on_notice) {
  MPR_RETURN_IF_ERROR(options.Validate());
  // Frames come as color images only: a channel on depth or infrared would fail every frame.
  {
    std::string others;
    for (const std::string& c : matcher.channels()) {
      const ChannelView* cv = matcher.view().FindChannel(c);
      if (cv != nullptr && matcher.options().weights.at(c) > 0 &&
          cv->modality() != Modality::kColor) {
        others += (others.empty() ? "" : ", ") + c;
      }
    }
    if (!others.empty()) {
      return Status::InvalidArgument(
          "live input gives color frames only, but the matcher also uses " + others +
          " (match the color channels alone, e.g. mapmatch --channels gist/color,ldb/color)");
    }
  }
  auto notices = [&]() {
    if (fixes == nullptr || !on_notice) return;
    for (const std::string& n : fixes->TakeNotices()) on_notice(n);
  };
  auto stopped = [&]() { return options.stop != nullptr && options.stop->load(); };
  while (!stopped()) {
    auto next = frames.Next();
    notices();
    if (stopped()) return Status::Ok();
    if (!next.ok()) return next.status();
    if (!next->has_value()) return Status::Ok();
    LiveFrame& f = **next;
    QueryFrame q;
    q.id = "frame" + std::to_string(f.index);
    q.color = f.image;
    LiveResult out;
    out.frame_time_s = f.time_s;
    out.video_frame_index = f.index;
    if (fixes != nullptr) {
      if (auto fix = fixes->Newest()) {
        out.fix_age_s = SteadySeconds() - fix->arrival_s;
        if (out.fix_age_s <= options.max_fix_age_s) {
          q.fix = fix->fix;
          out.fix_state = "fresh";
        } else {
          out.fix_state = "stale";
        }
      }
    }
    out.result = matcher.Push(q);
    out.dropped_frames = frames.dropped();
    if (on_result && !on_result(out)) return Status::Ok();
  }
  return Status::Ok();
}

nlohmann::json LiveResultToJson(const LiveResult& r) {
  nlohmann::json j = MatchResultToJson(r.result);
  j["frame_time_s"] = r.frame_time_s;
  j["video_frame_index"] = r.video_frame_index;
  j["dropped_frames"] = r.dropped_frames;
  j["fix"] = r.fix_state;
  j["fix_age_s"] = map::NumOrNull(r.fix_age_s);
  return j;
}

}  // namespace mpr::match
