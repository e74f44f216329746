// NMEA and gpsd fix sources (live_input.h: the fix policy).
#include <fcntl.h>
#include <gps.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <memory>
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

// What an NMEA source reads: standard input and a recorded log end for good at their end; a
// stream (a FIFO, a serial device) may come back: it is reopened.
enum class NmeaInput { kStdin, kLog, kStream };

// Opens `path` without blocking (a FIFO with no writer, a serial line without carrier detect);
// reads stay non-blocking (another reader of the same FIFO or tty may take the data between
// poll and read: EAGAIN, not a reader thread stuck in read). -1 with errno.
int OpenNmeaPath(const std::string& path) {
  return open(path.c_str(), O_RDONLY | O_NOCTTY | O_CLOEXEC | O_NONBLOCK);
}

bool IsStream(const struct stat& st) { return S_ISFIFO(st.st_mode) || S_ISCHR(st.st_mode); }

class NmeaSource : public FixSource {
 public:
  NmeaSource(int fd, std::string path, NmeaInput input)
      : fd_(fd),
        path_(std::move(path)),
        name_(fd == STDIN_FILENO ? "NMEA stdin" : path_),
        input_(input) {
    thread_ = std::thread([this] { Run(); });
  }
  ~NmeaSource() override {
    stop_ = true;
    thread_.join();
    if (fd_ >= 0 && fd_ != STDIN_FILENO) close(fd_);
  }
  std::optional<ArrivedFix> Newest() const override { return box_.Newest(); }
  std::vector<std::string> TakeNotices() override { return box_.Take(); }
  std::string name() const override { return name_; }

 private:
  void Emit(std::vector<map::GnssLogPoint>* points, const map::NmeaParser& parser) {
    for (const map::GnssLogPoint& p : *points) {
      if (input_ == NmeaInput::kLog && std::isfinite(p.utc_unix_s)) {
        // A recorded log plays in real time from the start of its run of dated epochs that
        // leads to the fix (a receiver's void epochs before its first lock count: the
        // recording started there; placeholder-dated ones do not), which arrives when the
        // source starts.
        if (!std::isfinite(first_utc_)) {
          const double start = parser.run_start_utc_s();
          first_utc_ = std::isfinite(start) && start <= p.utc_unix_s ? start : p.utc_unix_s;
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
  // Reads until the stream ends or fails (false: stop_ was set). *failure says how it ended.
  bool ReadUntilEnd(map::NmeaParser* parser, std::vector<map::GnssLogPoint>* points,
                    int64_t* line_no, size_t* reported, std::string* failure) {
    std::string pending;
    char buf[4096];
    while (!stop_) {
      pollfd p{fd_, POLLIN, 0};
      const int ready = poll(&p, 1, 100);
      if (ready == 0) {  // quiet line: the current epoch is complete as far as we know
        parser->Flush(points);
        Emit(points, *parser);
        continue;
      }
      const ssize_t n = ready < 0 ? -1 : read(fd_, buf, sizeof buf);
      if (n <= 0) {
        if (n < 0 && (errno == EINTR || errno == EAGAIN)) continue;
        *failure = n < 0 ? std::string("read failed: ") + std::strerror(errno)
                         : std::string("end of the NMEA stream");
        if (!pending.empty()) parser->FeedLine(pending, points, ++*line_no);
        parser->Flush(points);
        Emit(points, *parser);
        ReportSkips(*parser, reported);
        return true;
      }
      got_data_ = true;
      if (lost_announced_) {
        box_.Notice(name_ + ": NMEA stream back");
        lost_announced_ = false;
      }
      pending.append(buf, static_cast<size_t>(n));
      size_t start = 0, nl;
      while ((nl = pending.find('\n', start)) != std::string::npos) {
        parser->FeedLine(std::string_view(pending).substr(start, nl - start), points, ++*line_no);
        start = nl + 1;
        Emit(points, *parser);
        if (stop_) return false;
      }
      pending.erase(0, start);
      if (pending.size() > 65536) pending.clear();  // no newline in 64 KiB: not NMEA
      ReportSkips(*parser, reported);
    }
    return false;
  }
  void Run() {
    // A live receiver: dated by this machine's clock until an RMC sentence gives the date,
    // so a GGA-only receiver yields fixes (only their arrival times decide freshness), and
    // its clock may step back (a restart). A replayed log keeps the importer's rules (its
    // own dates; a clock date would make its later, earlier-dated fixes "backwards").
    map::NmeaParserOptions po;
    if (input_ != NmeaInput::kLog) {
      po.date = map::UtcNowIso8601().substr(0, 10);
      po.live = true;
    }
    map::NmeaParser parser(po);
    std::vector<map::GnssLogPoint> points;
    int64_t line_no = 0;
    size_t reported = 0;
    start_ = SteadySeconds();
    std::string failure;
    while (!stop_) {
      if (!ReadUntilEnd(&parser, &points, &line_no, &reported, &failure)) return;
      if (input_ != NmeaInput::kStream) {
        box_.Notice(name_ + ": " + failure + " (" + parser.counts().ToString() +
                    "); frames are matched ungated once the last fix is too old");
        return;
      }
      // A FIFO whose writer closed, a receiver unplugged: reopened until it is back (said
      // once each way, however often a reopened stream ends again without data); meanwhile
      // fixes age out. A stream that delivered data is reopened at once, before the old
      // descriptor is closed (a FIFO keeps a reader, so a writer that comes back at once
      // loses nothing); one that ended without data, after a second.
      if (!lost_announced_) {
        box_.Notice(name_ + ": " + failure + " (" + parser.counts().ToString() +
                    "); matching ungated once the last fix is too old, reopening it every 1 s");
        lost_announced_ = true;
      }
      if (!got_data_) SleepUnlessStopped(1.0, stop_);
      int next = stop_ ? -1 : OpenNmeaPath(path_);
      close(fd_);
      fd_ = -1;
      while (!stop_ && next < 0) {
        SleepUnlessStopped(1.0, stop_);
        if (!stop_) next = OpenNmeaPath(path_);
      }
      if (next < 0) return;
      struct stat st;
      if (fstat(next, &st) != 0 || !IsStream(st)) {  // the path is now a file, a folder, ...
        close(next);
        box_.Notice(name_ + ": no longer a pipe or device; not reopened again");
        return;
      }
      fd_ = next;
      got_data_ = false;
    }
  }

  int fd_;
  std::string path_, name_;
  NmeaInput input_;
  double first_utc_ = map::kNaN, start_ = 0;
  bool lost_announced_ = false;  // the end of a stream was said, its return not yet
  bool got_data_ = false;        // bytes came since the stream was (re)opened
  FixBox box_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// How long a connection may stay silent before it is taken for something other than gpsd
// (gpsd answers a connection with its VERSION message at once).
constexpr double kGpsdGreetingS = 5.0;

// How long the destructor waits for the connection thread to end: it ends within 0.2 s of a
// stop request unless libgps is inside a connection attempt (gps_open connects in blocking
// mode, and a host that drops the handshake keeps it there for minutes).
constexpr double kGpsdStopWaitS = 2.0;

class GpsdSource : public FixSource {
 public:
  GpsdSource(std::string host, std::string port, double retry_s)
      : shared_(std::make_shared<Shared>(std::move(host), std::move(port), retry_s)) {
    // Detached, holding the state it uses: a thread stuck in a connection attempt must not
    // keep the caller (a walk that ended, a Ctrl-C) waiting for the system's timeout.
    std::thread([s = shared_] {
      s->Run();
      s->Finished();
    }).detach();
  }
  ~GpsdSource() override {
    shared_->stop = true;
    shared_->WaitFinished(kGpsdStopWaitS);
  }
  std::optional<ArrivedFix> Newest() const override { return shared_->box.Newest(); }
  std::vector<std::string> TakeNotices() override { return shared_->box.Take(); }
  std::string name() const override { return shared_->name(); }

 private:
  // Everything the connection thread touches; shared with it, so that it may outlive the
  // source.
  struct Shared {
    Shared(std::string host, std::string port, double retry_s)
        : host_(std::move(host)), port_(std::move(port)), retry_s_(retry_s) {}

    std::string name() const {
      return "gpsd " + (host_.find(':') != std::string::npos ? "[" + host_ + "]" : host_) + ":" +
             port_;
    }
    void Finished() {
      std::lock_guard<std::mutex> lock(done_mu_);
      done_ = true;
      done_cv_.notify_all();
    }
    // Waits at most `s` seconds for Run to return; true if it did.
    bool WaitFinished(double s) {
      std::unique_lock<std::mutex> lock(done_mu_);
      return done_cv_.wait_for(lock, std::chrono::duration<double>(s), [&] { return done_; });
    }

    // What the last notice said, so that each state is reported once.
    enum class State { kStarting, kUp, kUnreachable, kLost, kNotGpsd };

    void Say(State state, const std::string& text) {
      if (state_ == state) return;
      state_ = state;
      if (!text.empty()) box.Notice(name() + ": " + text);
    }
    std::string Retrying() const {
      return "; matching ungated, retrying every " + map::Num(retry_s_) + " s";
    }
    void Run() {
      // libgps writes to the socket with write(): on a connection the peer reset that raises
      // SIGPIPE, which would end the whole process. Blocked in this thread, the write fails
      // with EPIPE instead (the signal stays pending on this thread and goes with it).
      sigset_t pipe_set;
      sigemptyset(&pipe_set);
      sigaddset(&pipe_set, SIGPIPE);
      pthread_sigmask(SIG_BLOCK, &pipe_set, nullptr);
      while (!stop) {
        gps_data_t data;
        std::memset(&data, 0, sizeof data);
        if (gps_open(host_.c_str(), port_.c_str(), &data) != 0) {
          // After "connection lost" or "not gpsd", an unreachable retry is the same outage.
          const bool said = state_ == State::kLost || state_ == State::kNotGpsd;
          Say(State::kUnreachable,
              said ? "" : std::string("not reachable (") + gps_errstr(errno) + ")" + Retrying());
          SleepUnlessStopped(retry_s_, stop);
          continue;
        }
        // A peer that vanishes without closing (a host that rebooted, a network that dropped)
        // sends nothing, and gpsd may be silent for long anyway: TCP keepalive probes find the
        // dead connection in about 20 s, so it is reported lost and retried.
        const int on = 1, idle_s = 10, interval_s = 3, probes = 3;
        setsockopt(data.gps_fd, SOL_SOCKET, SO_KEEPALIVE, &on, sizeof on);
        setsockopt(data.gps_fd, IPPROTO_TCP, TCP_KEEPIDLE, &idle_s, sizeof idle_s);
        setsockopt(data.gps_fd, IPPROTO_TCP, TCP_KEEPINTVL, &interval_s, sizeof interval_s);
        setsockopt(data.gps_fd, IPPROTO_TCP, TCP_KEEPCNT, &probes, sizeof probes);
        gps_stream(&data, WATCH_ENABLE | WATCH_JSON, nullptr);
        // "connected" only once gpsd has spoken: a port that accepts the connection but is not
        // gpsd (another service, a proxy) is no source of fixes.
        bool gpsd = false, lost = false;
        double last_utc = map::kNaN;
        const double connected_at = SteadySeconds();
        while (!stop && !lost) {
          // Checked on every turn: a peer that keeps sending what is not gpsd never goes quiet.
          if (!gpsd && SteadySeconds() - connected_at > kGpsdGreetingS) break;
          if (!gps_waiting(&data, 200000)) continue;  // 0.2 s: re-check stop
          errno = 0;
          data.set = 0;  // what this read brings: a SKY report carries no position
          const int n = gps_read(&data, nullptr, 0);
          if (n < 0) {
            lost = true;
            break;
          }
          if (n == 0) {
            // Bytes without a whole line (gps_waiting stays true on them): wait for more on the
            // socket instead of spinning.
            pollfd pf{data.gps_fd, POLLIN, 0};
            poll(&pf, 1, 200);
            continue;
          }
          if (!gpsd && (data.set & (VERSION_SET | MODE_SET | LATLON_SET | SATELLITE_SET)) != 0) {
            gpsd = true;
            Say(State::kUp, state_ == State::kStarting ? "" : "connected");
          }
          // Dead reckoning alone, a surveyed-in time receiver and a simulator give no measured
          // position (as NMEA's GGA qualities 6-8 and RMC modes E/M/S, which the parser refuses).
          const bool measured = data.fix.status != STATUS_DR && data.fix.status != STATUS_TIME &&
                                data.fix.status != STATUS_SIM;
          if ((data.set & LATLON_SET) && data.fix.mode >= MODE_2D && measured &&
              std::isfinite(data.fix.latitude) && std::isfinite(data.fix.longitude)) {
            const double utc = data.fix.time.tv_sec > 0
                                   ? data.fix.time.tv_sec + data.fix.time.tv_nsec * 1e-9
                                   : map::kNaN;
            // A report repeating the last fix's time is not a new fix; an earlier time (a log
            // replayed in a loop, a receiver correcting its clock) is one.
            if (std::isfinite(utc) && utc == last_utc) continue;
            map::GnssFix f;
            f.lat_deg = data.fix.latitude;
            f.lon_deg = data.fix.longitude;
            if (data.fix.mode >= MODE_3D && std::isfinite(data.fix.altHAE))
              f.alt_m = data.fix.altHAE;
            // gpsd's error estimates are 95% figures per axis (its UERE constants are): the
            // 1-sigma horizontal accuracy the gate widens by is hypot(epx, epy) / 1.96, as NMEA's
            // GST gives hypot(sd_lat, sd_lon); eph alone when the axes are missing.
            const double sigma95 = std::isfinite(data.fix.epx) && std::isfinite(data.fix.epy)
                                       ? std::hypot(data.fix.epx, data.fix.epy)
                                       : data.fix.eph;
            if (std::isfinite(sigma95) && sigma95 > 0) f.accuracy_m = sigma95 / 1.96;
            box.Put(f, utc);
            if (std::isfinite(utc)) last_utc = utc;
          }
        }
        if (!lost) gps_stream(&data, WATCH_DISABLE, nullptr);  // nothing to tell a dead peer
        gps_close(&data);
        if (stop) break;
        if (!gpsd) {
          Say(State::kNotGpsd, "connected, but it does not answer as gpsd" + Retrying());
        } else {
          Say(State::kLost, "connection lost" + Retrying());
        }
        SleepUnlessStopped(retry_s_, stop);
      }
    }

    FixBox box;
    std::atomic<bool> stop{false};

   private:
    std::string host_, port_;
    double retry_s_;
    State state_ = State::kStarting;
    std::mutex done_mu_;
    std::condition_variable done_cv_;
    bool done_ = false;
  };

  std::shared_ptr<Shared> shared_;
};

}  // namespace

Result<std::unique_ptr<FixSource>> OpenNmeaFixSource(const std::string& path) {
  if (path == "-") {
    // Standard input redirected from a recorded log (`< walk.nmea`) is that log, replayed in
    // real time; read as a live stream it would deliver every fix at once, and the route's
    // last fix would gate the first frames.
    struct stat st;
    const bool file = fstat(STDIN_FILENO, &st) == 0 && S_ISREG(st.st_mode);
    return std::unique_ptr<FixSource>(
        new NmeaSource(STDIN_FILENO, path, file ? NmeaInput::kLog : NmeaInput::kStdin));
  }
  const int fd = OpenNmeaPath(path);
  if (fd < 0) {
    if (errno == ENOENT) return Status::NotFound(path + ": no such file or device");
    return Status::IoError(path + ": cannot be opened: " + std::strerror(errno));
  }
  struct stat st;
  if (fstat(fd, &st) != 0) {
    const int e = errno;
    close(fd);
    return Status::IoError(path + ": cannot be examined: " + std::strerror(e));
  }
  NmeaInput input = NmeaInput::kStream;
  if (S_ISREG(st.st_mode)) {
    input = NmeaInput::kLog;
  } else if (!IsStream(st)) {
    close(fd);
    return Status::InvalidArgument(
        path + ": " + (S_ISDIR(st.st_mode) ? "a directory" : "neither a file nor a stream") +
        ", not an NMEA log, pipe or serial device");
  }
  return std::unique_ptr<FixSource>(new NmeaSource(fd, path, input));
}

Result<std::unique_ptr<FixSource>> OpenGpsdFixSource(const std::string& host_port, double retry_s) {
  const size_t colon = host_port.rfind(':');
  std::string host = colon == std::string::npos ? "" : host_port.substr(0, colon);
  const std::string port = colon == std::string::npos ? "" : host_port.substr(colon + 1);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {  // "[::1]:2947"
    host = host.substr(1, host.size() - 2);
  }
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
