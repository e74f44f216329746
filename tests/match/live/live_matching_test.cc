// RunLiveMatching's loop: every frame a source delivers is matched and reported in order, and a
// stop request (LiveMatchOptions::stop, set by a signal handler on a device) ends the stream
// cleanly between two frames.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>
#include <opencv2/core.hpp>

#include "../matcher/synthetic_map.h"
#include "mpr/match/live/live_input.h"
#include "mpr/match/matcher/map_view.h"
#include "mpr/match/matcher/matcher.h"

namespace mpr::match {
namespace {

// Delivers `count` gray frames (count < 0: without end); `on_next(k)` runs inside the k-th
// (0-based) call of Next, before its frame is returned.
class FakeFrames : public FrameSource {
 public:
  FakeFrames(int64_t count, std::function<void(int64_t)> on_next)
      : count_(count), on_next_(std::move(on_next)) {}
  Result<std::optional<LiveFrame>> Next() override {
    const int64_t k = calls_++;
    if (on_next_) on_next_(k);
    if (count_ >= 0 && k >= count_) return std::optional<LiveFrame>();
    LiveFrame f;
    f.image = cv::Mat(48, 64, CV_8UC3, cv::Scalar(90, 90, 90));
    f.index = k;
    f.time_s = 0.1 * static_cast<double>(k);
    return std::optional<LiveFrame>(std::move(f));
  }
  bool live() const override { return true; }
  int64_t dropped() const override { return 0; }
  int64_t skipped() const override { return 0; }
  std::string name() const override { return "fake"; }
  int64_t calls() const { return calls_; }

 private:
  int64_t count_;
  std::function<void(int64_t)> on_next_;
  int64_t calls_ = 0;
};

Matcher MakeMatcher() {
  std::mt19937_64 rng(3);
  testing::SyntheticMapOptions o;
  o.segment_sizes = {60};
  auto view = MapView::FromRouteMap(testing::SyntheticMap(rng, o), {}, "synthetic");
  REQUIRE(view.ok());
  MatcherOptions mo;
  mo.decision = DecisionRule::kPaper;
  mo.create_extractors = false;  // Push of an image is then an error result: the walk goes on.
  auto m = Matcher::Create(*view, mo);
  REQUIRE(m.ok());
  return std::move(m).value();
}

std::vector<int64_t> Run(Matcher& matcher, FakeFrames& frames, const std::atomic<bool>* stop,
                         const std::function<void(int64_t)>& after_result = {}) {
  LiveMatchOptions lo;
  lo.stop = stop;
  std::vector<int64_t> seen;
  const Status s = RunLiveMatching(matcher, frames, nullptr, lo,
                                   [&](const LiveResult& r) {
                                     seen.push_back(r.video_frame_index);
                                     if (after_result) after_result(r.video_frame_index);
                                     return true;
                                   },
                                   {});
  INFO(s.ToString());
  CHECK(s.ok());
  return seen;
}

TEST_CASE("a live stream reports every frame in order until its end", "[live]") {
  Matcher matcher = MakeMatcher();
  std::atomic<bool> stop{false};
  FakeFrames frames(5, {});
  CHECK(Run(matcher, frames, &stop) == std::vector<int64_t>{0, 1, 2, 3, 4});
  CHECK(frames.calls() == 6);  // the sixth call said "end"
}

TEST_CASE("a stop request ends a live stream between two frames", "[live]") {
  Matcher matcher = MakeMatcher();
  SECTION("set before the call: no frame is taken") {
    std::atomic<bool> stop{true};
    FakeFrames frames(-1, {});
    CHECK(Run(matcher, frames, &stop).empty());
    CHECK(frames.calls() == 0);
  }
  SECTION("set after a result: the next frame is not taken") {
    std::atomic<bool> stop{false};
    FakeFrames frames(-1, {});
    const auto seen = Run(matcher, frames, &stop, [&](int64_t k) {
      if (k == 2) stop.store(true);
    });
    CHECK(seen == std::vector<int64_t>{0, 1, 2});
    CHECK(frames.calls() == 3);
  }
  SECTION("set while a frame is awaited (a signal during Next): that frame is not matched") {
    std::atomic<bool> stop{false};
    FakeFrames frames(-1, [&](int64_t k) {
      if (k == 3) stop.store(true);
    });
    CHECK(Run(matcher, frames, &stop) == std::vector<int64_t>{0, 1, 2});
    CHECK(frames.calls() == 4);
  }
  SECTION("no stop flag: the stream runs to the source's end") {
    FakeFrames frames(3, {});
    CHECK(Run(matcher, frames, nullptr) == std::vector<int64_t>{0, 1, 2});
  }
}

TEST_CASE("a gpsd source stuck connecting is destroyed without waiting for the system", "[live]") {
  // A listener on 127.0.0.1 that never accepts, its queue full: the kernel drops every further
  // handshake, so a connect() there stays blocked until the system gives up (about 2 min).
  const int listener = socket(AF_INET, SOCK_STREAM, 0);
  REQUIRE(listener >= 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  REQUIRE(listen(listener, 0) == 0);
  socklen_t len = sizeof addr;
  REQUIRE(getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &len) == 0);
  std::vector<int> fillers;
  bool full = false;
  for (int i = 0; i < 16 && !full; ++i) {
    const int c = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK, 0);
    REQUIRE(c >= 0);
    fillers.push_back(c);
    const int r = connect(c, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
    if (r == 0) continue;
    REQUIRE(errno == EINPROGRESS);
    pollfd pf{c, POLLOUT, 0};
    full = poll(&pf, 1, 300) == 0;  // still connecting: the queue is full
  }
  REQUIRE(full);

  auto source = OpenGpsdFixSource("127.0.0.1:" + std::to_string(ntohs(addr.sin_port)), 1.0);
  REQUIRE(source.ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // inside gps_open by now
  CHECK_FALSE((*source)->Newest().has_value());
  const auto t0 = std::chrono::steady_clock::now();
  source->reset();
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // The attempt was still blocked (so the destructor used its whole wait, 2 s) and the
  // destructor did not wait for the system's connect timeout.
  INFO("waited " << waited << " s");
  CHECK(waited >= 1.5);
  CHECK(waited < 10.0);
  for (int c : fillers) close(c);
  close(listener);
}

}  // namespace
}  // namespace mpr::match
