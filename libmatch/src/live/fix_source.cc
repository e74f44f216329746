// NMEA and gpsd fix sources (live_input.h: the fix policy).
#include <fcntl.h>
#include <gps.h>
#include <poll.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <mutex>
#include <thread>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"
#include "mpr/map/import/gnss_log.h"
#include "mpr/match/live/live_input.h"

namespace mpr::match {
namespace {

// Shared state of a source: the newest fix and the notices, under one mutex.
class FixBox {
 public:
  void Put(const map::GnssFix& fix, double utc_unix_s) {
    std::lock_guard<std::mutex> lock(mu_);
    newest_ = ArrivedFix{fix, utc_unix_s, SteadySeconds()};
  }
  std::optional<ArrivedFix> Newest() const {
    std::lock_guard<std::mutex> lock(mu_);
    return newest_;
  }
  void Notice(const std::string& text) {
    std::lock_guard<std::mutex> lock(mu_);
    notices_.push_back(text);
  }
  std::vector<std::string> Take() {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<std::string> out;
    out.swap(notices_);
    return out;
  }

 private:
  mutable std::mutex mu_;
  std::optional<ArrivedFix> newest_;
  std::vector<std::string> notices_;
};

// Sleeps up to `s` seconds, waking early when `stop` is set.
void SleepUnlessStopped(double s, const std::atomic<bool>& stop) {
  const double end = SteadySeconds() + s;
  while (!stop && SteadySeconds() < end) std::this_thread::sleep_for(std::chrono::milliseconds(20));
}

class NmeaSource : public FixSource {
 public:
  NmeaSource(int fd, std::string name, bool replay)
      : fd_(fd), name_(std::move(name)), replay_(replay) {
    thread_ = std::thread([this] { Run(); });
  }
  ~NmeaSource() override {
    stop_ = true;
    thread_.join();
    if (fd_ != STDIN_FILENO) close(fd_);
  }
  std::optional<ArrivedFix> Newest() const override { return box_.Newest(); }
  std::vector<std::string> TakeNotices() override { return box_.Take(); }
  std::string name() const override { return name_; }

 private:
  void Emit(std::vector<map::GnssLogPoint>* points) {
    for (const map::GnssLogPoint& p : *points) {
      if (replay_ && std::isfinite(p.utc_unix_s)) {  // a recorded log plays in real time
        if (!std::isfinite(first_utc_)) {
          first_utc_ = p.utc_unix_s;
          start_ = SteadySeconds();
        }
        SleepUnlessStopped(start_ + (p.utc_unix_s - first_utc_) - SteadySeconds(), stop_);
        if (stop_) return;
      }
      box_.Put(p.fix, p.utc_unix_s);
    }
    points->clear();
  }
  void ReportSkips(const map::NmeaParser& parser, size_t* reported) {
    const auto& w = parser.warnings();
    for (; *reported < w.size(); ++*reported) box_.Notice(name_ + ": " + w[*reported]);
  }
  void Run() {
    // A live receiver: dated by this machine's clock until an RMC sentence gives the date,
    // so a GGA-only receiver yields fixes (only their arrival times decide freshness), and
    // its clock may step back (a restart). A replayed log keeps the importer's rules (its
    // own dates; a clock date would make its later, earlier-dated fixes "backwards").
    map::NmeaParserOptions po;
    if (!replay_) {
      po.date = map::UtcNowIso8601().substr(0, 10);
      po.live = true;
    }
    map::NmeaParser parser(po);
    std::vector<map::GnssLogPoint> points;
    std::string pending;
    int64_t line_no = 0;
    size_t reported = 0;
    char buf[4096];
    while (!stop_) {
      pollfd p{fd_, POLLIN, 0};
      const int ready = poll(&p, 1, 100);
      if (ready == 0) {  // quiet line: the current epoch is complete as far as we know
        parser.Flush(&points);
        Emit(&points);
        continue;
      }
      const ssize_t n = ready < 0 ? -1 : read(fd_, buf, sizeof buf);
      if (n <= 0) {
        if (n < 0 && (errno == EINTR || errno == EAGAIN)) continue;
        if (!pending.empty()) parser.FeedLine(pending, &points, ++line_no);
        parser.Flush(&points);
        Emit(&points);
        ReportSkips(parser, &reported);
        box_.Notice(name_ + ": " +
                    (n < 0 ? std::string("read failed: ") + std::strerror(errno)
                           : std::string("end of the NMEA stream")) +
                    " (" + parser.counts().ToString() +
                    "); frames are matched ungated once "
                    "the last fix is too old");
        return;
      }
      pending.append(buf, static_cast<size_t>(n));
      size_t start = 0, nl;
      while ((nl = pending.find('\n', start)) != std::string::npos) {
        parser.FeedLine(std::string_view(pending).substr(start, nl - start), &points, ++line_no);
        start = nl + 1;
        Emit(&points);
        if (stop_) return;
      }
      pending.erase(0, start);
      if (pending.size() > 65536) pending.clear();  // no newline in 64 KiB: not NMEA
      ReportSkips(parser, &reported);
    }
  }

  int fd_;
  std::string name_;
  bool replay_;
  double first_utc_ = map::kNaN, start_ = 0;
  FixBox box_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

class GpsdSource : public FixSource {
 public:
  GpsdSource(std::string host, std::string port, double retry_s)
      : host_(std::move(host)), port_(std::move(port)), retry_s_(retry_s) {
    thread_ = std::thread([this] { Run(); });
  }
  ~GpsdSource() override {
    stop_ = true;
    thread_.join();
  }
  std::optional<ArrivedFix> Newest() const override { return box_.Newest(); }
  std::vector<std::string> TakeNotices() override { return box_.Take(); }
  std::string name() const override { return "gpsd " + host_ + ":" + port_; }

 private:
  void Run() {
    bool was_down = false, ever_up = false;
    while (!stop_) {
      gps_data_t data;
      std::memset(&data, 0, sizeof data);
      if (gps_open(host_.c_str(), port_.c_str(), &data) != 0) {
        if (!was_down) {
          box_.Notice(name() + ": not reachable (" + gps_errstr(errno) +
                      "); matching ungated, retrying every " + map::Num(retry_s_) + " s");
          was_down = true;
        }
        SleepUnlessStopped(retry_s_, stop_);
        continue;
      }
      if (was_down || !ever_up) {
        if (was_down) box_.Notice(name() + ": connected");
        was_down = false;
        ever_up = true;
      }
      gps_stream(&data, WATCH_ENABLE | WATCH_JSON, nullptr);
      bool lost = false;
      while (!stop_ && !lost) {
        if (!gps_waiting(&data, 200000)) {  // 0.2 s: re-check stop_
          continue;
        }
        errno = 0;
        if (gps_read(&data, nullptr, 0) < 0) {
          lost = true;
          break;
        }
        if ((data.set & LATLON_SET) && data.fix.mode >= MODE_2D &&
            std::isfinite(data.fix.latitude) && std::isfinite(data.fix.longitude)) {
          map::GnssFix f;
          f.lat_deg = data.fix.latitude;
          f.lon_deg = data.fix.longitude;
          if (data.fix.mode >= MODE_3D && std::isfinite(data.fix.altHAE)) f.alt_m = data.fix.altHAE;
          const double utc = data.fix.time.tv_sec > 0
                                 ? data.fix.time.tv_sec + data.fix.time.tv_nsec * 1e-9
                                 : map::kNaN;
          box_.Put(f, utc);
        }
      }
      gps_stream(&data, WATCH_DISABLE, nullptr);
      gps_close(&data);
      if (lost && !stop_) {
        box_.Notice(name() + ": connection lost; matching ungated, retrying every " +
                    map::Num(retry_s_) + " s");
        was_down = true;
        SleepUnlessStopped(retry_s_, stop_);
      }
    }
  }

  std::string host_, port_;
  double retry_s_;
  FixBox box_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace

Result<std::unique_ptr<FixSource>> OpenNmeaFixSource(const std::string& path) {
  if (path == "-") {
    return std::unique_ptr<FixSource>(new NmeaSource(STDIN_FILENO, "NMEA stdin", false));
  }
  const int fd = open(path.c_str(), O_RDONLY | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return Status::NotFound(path + ": no such file or device");
    return Status::IoError(path + ": cannot be opened: " + std::strerror(errno));
  }
  struct stat st;
  const bool regular = fstat(fd, &st) == 0 && S_ISREG(st.st_mode);
  return std::unique_ptr<FixSource>(new NmeaSource(fd, path, regular));
}

Result<std::unique_ptr<FixSource>> OpenGpsdFixSource(const std::string& host_port, double retry_s) {
  const size_t colon = host_port.rfind(':');
  const std::string host = colon == std::string::npos ? "" : host_port.substr(0, colon);
  const std::string port = colon == std::string::npos ? "" : host_port.substr(colon + 1);
  if (host.empty() || port.empty() || port.find_first_not_of("0123456789") != std::string::npos ||
      port.size() > 5 || std::stoi(port) < 1 || std::stoi(port) > 65535) {
    return Status::InvalidArgument("gpsd: '" + host_port +
                                   "' is not HOST:PORT (e.g. 127.0.0.1:2947)");
  }
  if (!(retry_s > 0) || !std::isfinite(retry_s)) {
    return Status::InvalidArgument("gpsd: retry_s must be finite > 0");
  }
  return std::unique_ptr<FixSource>(new GpsdSource(host, port, retry_s));
}

}  // namespace mpr::match
