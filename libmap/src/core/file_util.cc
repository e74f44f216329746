#include "mpr/map/core/file_util.h"

#include <fcntl.h>
#include <openssl/evp.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>

namespace fs = std::filesystem;

namespace mpr::map {
namespace {

// Live temporary paths, for the signal handler. A fixed-size table of C strings so that the
// handler only reads plain memory and calls unlink() (async-signal-safe).
constexpr int kMaxLive = 64;
constexpr int kMaxPath = 4096;
char g_live_paths[kMaxLive][kMaxPath];
std::atomic<bool> g_live_used[kMaxLive];
std::mutex g_live_mutex;
std::atomic<unsigned> g_counter{0};

int RegisterLive(const std::string& path) {
  std::lock_guard<std::mutex> lock(g_live_mutex);
  if (path.size() >= kMaxPath) return -1;
  for (int i = 0; i < kMaxLive; ++i) {
    if (!g_live_used[i].load()) {
      std::memcpy(g_live_paths[i], path.c_str(), path.size() + 1);
      g_live_used[i].store(true);
      return i;
    }
  }
  return -1;
}

void UnregisterLive(const std::string& path) {
  std::lock_guard<std::mutex> lock(g_live_mutex);
  for (int i = 0; i < kMaxLive; ++i) {
    if (g_live_used[i].load() && path == g_live_paths[i]) g_live_used[i].store(false);
  }
}

extern "C" void CleanupSignalHandler(int sig) {
  for (int i = 0; i < kMaxLive; ++i) {
    if (g_live_used[i].load()) unlink(g_live_paths[i]);
  }
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

std::string ErrnoText() { return std::strerror(errno); }

}  // namespace

AtomicOutput::AtomicOutput(std::string final_path) : final_path_(std::move(final_path)) {
  fs::path p(final_path_);
  std::string name = p.filename().string();
  std::string dir = p.parent_path().string();
  const std::string suffix =
      ".tmp-" + std::to_string(getpid()) + "-" + std::to_string(g_counter.fetch_add(1));
  // A name near the file system's limit (255 bytes) still gets a temporary name that fits: its
  // copy in the temporary name is shortened (the pid and counter keep it unique), so a long
  // output name does not fail only when the finished work is written.
  constexpr size_t kNameMax = 255;
  if (1 + name.size() + suffix.size() > kNameMax) name.resize(kNameMax - 1 - suffix.size());
  temp_path_ = (dir.empty() ? std::string() : dir + "/") + "." + name + suffix;
  RegisterLive(temp_path_);
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) std::remove(temp_path_.c_str());
  UnregisterLive(temp_path_);
}

Status AtomicOutput::Flush() {
  if (flushed_) return Status::Ok();
  int fd = open(temp_path_.c_str(), O_RDONLY);
  if (fd < 0) {
    return Status::IoError("cannot write " + final_path_ + " (opening " + temp_path_ +
                           "): " + ErrnoText());
  }
  if (fsync(fd) != 0) {
    const std::string err = ErrnoText();
    close(fd);
    return Status::IoError("cannot write " + final_path_ + " (flushing " + temp_path_ +
                           "): " + err);
  }
  close(fd);
  flushed_ = true;
  return Status::Ok();
}

Status AtomicOutput::Commit() {
  if (committed_) return Status::Internal("AtomicOutput committed twice: " + final_path_);
  MPR_RETURN_IF_ERROR(Flush());
  // Renaming onto a device, a pipe or a folder would replace it (as root, /dev/null itself).
  struct stat st;
  const bool exists = stat(final_path_.c_str(), &st) == 0;
  if (exists && !S_ISREG(st.st_mode)) {
    return Status::IoError("cannot write " + final_path_ +
                           ": it exists and is not a regular file (a device, pipe or folder), "
                           "which writing it atomically would replace");
  }
  // The replaced file's permission bits carry over (a map kept private stays so); best effort:
  // a file system that refuses chmod (some network mounts) keeps the new file's own mode.
  if (exists) (void)chmod(temp_path_.c_str(), st.st_mode & 07777);
  if (std::rename(temp_path_.c_str(), final_path_.c_str()) != 0) {
    return Status::IoError("cannot write " + final_path_ + " (renaming " + temp_path_ +
                           "): " + ErrnoText());
  }
  committed_ = true;
  return Status::Ok();
}

Status WriteFileAtomically(const std::string& path, const std::string& contents) {
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path(), std::ios::binary | std::ios::trunc);
    // Errors name the file asked for first (the temporary name means nothing to the caller).
    if (!f) {
      return Status::IoError("cannot write " + path + " (creating " + out.temp_path() +
                             "): " + ErrnoText());
    }
    f.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    f.flush();
    if (!f) {
      return Status::IoError("cannot write " + path + " (writing " + out.temp_path() +
                             "): " + ErrnoText());
    }
  }
  return out.Commit();
}

Status AtomicOutputBatch::Write(const std::string& path, const void* data, size_t size) {
  if (committed_) return Status::Internal("AtomicOutputBatch written after Commit: " + path);
  auto out = std::make_unique<AtomicOutput>(path);
  {
    std::ofstream f(out->temp_path(), std::ios::binary | std::ios::trunc);
    if (!f) {
      return Status::IoError("cannot write " + path + " (creating " + out->temp_path() +
                             "): " + ErrnoText());
    }
    f.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
    f.flush();
    if (!f) {
      return Status::IoError("cannot write " + path + " (writing " + out->temp_path() +
                             "): " + ErrnoText());
    }
  }
  outputs_.push_back(std::move(out));
  return Status::Ok();
}

Status AtomicOutputBatch::Commit() {
  if (committed_) return Status::Internal("AtomicOutputBatch committed twice");
  // Everything that can be checked before the first rename is: so a folder or a device among
  // the final paths, or a file that cannot be flushed, replaces nothing.
  for (const auto& out : outputs_) {
    struct stat st;
    if (stat(out->final_path().c_str(), &st) == 0 && !S_ISREG(st.st_mode)) {
      return Status::IoError("cannot write " + out->final_path() +
                             ": it exists and is not a regular file (a device, pipe or folder), "
                             "which writing it atomically would replace");
    }
    MPR_RETURN_IF_ERROR(out->Flush());
  }
  for (const auto& out : outputs_) MPR_RETURN_IF_ERROR(out->Commit());
  committed_ = true;
  return Status::Ok();
}

void InstallCleanupSignalHandlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
      // A signal the process was started ignoring (nohup, a background job's SIGINT) stays
      // ignored: handling it would end a run its caller meant to survive the signal.
      struct sigaction old {};
      if (sigaction(sig, nullptr, &old) == 0 && old.sa_handler == SIG_IGN) continue;
      std::signal(sig, CleanupSignalHandler);
    }
  });
}

Result<std::string> ReadFileToString(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return Status::NotFound("cannot open " + path + ": " + ErrnoText());
  std::ostringstream ss;
  ss << f.rdbuf();
  if (f.bad()) return Status::IoError("cannot read " + path);
  return ss.str();
}

namespace {
std::string ToHex(const unsigned char* d, unsigned n) {
  static const char* kHex = "0123456789abcdef";
  std::string s(2 * n, '0');
  for (unsigned i = 0; i < n; ++i) {
    s[2 * i] = kHex[d[i] >> 4];
    s[2 * i + 1] = kHex[d[i] & 15];
  }
  return s;
}
struct MdCtxDeleter {
  void operator()(EVP_MD_CTX* c) const { EVP_MD_CTX_free(c); }
};
}  // namespace

Result<std::string> Sha256File(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return Status::NotFound("cannot open " + path + ": " + ErrnoText());
  std::unique_ptr<EVP_MD_CTX, MdCtxDeleter> ctx(EVP_MD_CTX_new());
  if (!ctx || EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) != 1) {
    return Status::Internal("SHA-256 initialisation failed");
  }
  std::vector<char> buf(1 << 16);
  while (f) {
    f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    const std::streamsize n = f.gcount();
    if (n > 0) EVP_DigestUpdate(ctx.get(), buf.data(), static_cast<size_t>(n));
  }
  if (f.bad()) return Status::IoError("cannot read " + path);
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned len = 0;
  EVP_DigestFinal_ex(ctx.get(), md, &len);
  return ToHex(md, len);
}

std::string Sha256Hex(const void* data, size_t size) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned len = 0;
  EVP_Digest(data, size, md, &len, EVP_sha256(), nullptr);
  return ToHex(md, len);
}

bool SameFile(const std::string& a, const std::string& b) {
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return fs::weakly_canonical(a, ec) == fs::weakly_canonical(b, ec);
}

Status CheckJpegComplete(const std::string& name, const void* data, size_t size) {
  const auto* b = static_cast<const unsigned char*>(data);
  if (size < 2 || b[0] != 0xFF || b[1] != 0xD8) return Status::Ok();
  auto truncated = [&]() {
    return Status::Corrupt(name + ": truncated JPEG: its " + std::to_string(size) +
                           " bytes end before the end-of-image marker");
  };
  size_t pos = 2;
  while (true) {
    if (pos >= size) return truncated();
    // Stray bytes before a marker: libjpeg skips them with a warning, and so do we.
    while (pos < size && b[pos] != 0xFF) ++pos;
    if (pos >= size) return truncated();
    while (pos < size && b[pos] == 0xFF) ++pos;  // Fill bytes before a marker.
    if (pos >= size) return truncated();
    const unsigned char marker = b[pos++];
    if (marker == 0xD9) return Status::Ok();                             // End of image.
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;  // No length.
    if (pos + 2 > size) return truncated();
    const size_t length = (static_cast<size_t>(b[pos]) << 8) | b[pos + 1];
    if (length < 2) {
      return Status::Corrupt(name + ": corrupt JPEG: segment length " + std::to_string(length) +
                             " at byte " + std::to_string(pos));
    }
    if (pos + length > size) return truncated();
    pos += length;
    if (marker != 0xDA) continue;
    // Entropy-coded data of the scan: up to an FF followed by a byte that is neither a
    // stuffed 00, a restart marker nor another fill byte.
    while (true) {
      while (pos < size && b[pos] != 0xFF) ++pos;
      if (pos + 1 >= size) return truncated();
      const unsigned char next = b[pos + 1];
      if (next == 0x00 || (next >= 0xD0 && next <= 0xD7)) {
        pos += 2;
      } else if (next == 0xFF) {
        ++pos;
      } else {
        break;  // A marker: the loop above reads it.
      }
    }
  }
}

namespace {

Status CheckPixels(const std::string& name, const char* format, uint64_t width, uint64_t height,
                   int64_t max_pixels) {
  if (width == 0 || height == 0) {
    return Status::Corrupt(name + ": corrupt " + format + ": its header gives a size of " +
                           std::to_string(width) + " x " + std::to_string(height) + " pixels");
  }
  if (width * height > static_cast<uint64_t>(max_pixels)) {
    return Status::InvalidArgument(name + ": " + format + " of " + std::to_string(width) + " x " +
                                   std::to_string(height) + " pixels, more than the " +
                                   std::to_string(max_pixels) +
                                   " pixels an image may have; scale it down first");
  }
  return Status::Ok();
}

uint64_t Be32(const unsigned char* p) {
  return (uint64_t{p[0]} << 24) | (uint64_t{p[1]} << 16) | (uint64_t{p[2]} << 8) | p[3];
}

// The size in a JPEG's first start-of-frame segment (the segments before the first scan).
Status CheckJpegSize(const std::string& name, const unsigned char* b, size_t size,
                     int64_t max_pixels) {
  size_t pos = 2;
  while (pos + 4 <= size) {
    while (pos < size && b[pos] != 0xFF) ++pos;
    while (pos < size && b[pos] == 0xFF) ++pos;
    if (pos + 3 > size) break;
    const unsigned char marker = b[pos++];
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (marker == 0xDA || marker == 0xD9) break;  // a scan before any frame header
    const size_t length = (static_cast<size_t>(b[pos]) << 8) | b[pos + 1];
    const bool sof =
        marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (sof) {
      if (length < 7 || pos + 7 > size) break;
      const uint64_t height = (uint64_t{b[pos + 3]} << 8) | b[pos + 4];
      const uint64_t width = (uint64_t{b[pos + 5]} << 8) | b[pos + 6];
      // A height of 0 is legal in JPEG (given later by a DNL marker): the width still counts.
      if (height == 0) return CheckPixels(name, "JPEG", width, 1, max_pixels);
      return CheckPixels(name, "JPEG", width, height, max_pixels);
    }
    pos += length;
  }
  return Status::Ok();  // libjpeg reports a JPEG without a frame header
}

Status CheckPng(const std::string& name, const unsigned char* b, size_t size, int64_t max_pixels) {
  auto truncated = [&]() {
    return Status::Corrupt(name + ": truncated PNG: its " + std::to_string(size) +
                           " bytes end before the IEND chunk");
  };
  size_t pos = 8;
  bool first = true;
  while (true) {
    if (pos + 8 > size) return truncated();
    const uint64_t length = Be32(b + pos);
    const std::string type(reinterpret_cast<const char*>(b + pos + 4), 4);
    if (length > 0x7FFFFFFFu) {
      return Status::Corrupt(name + ": corrupt PNG: chunk length " + std::to_string(length) +
                             " at byte " + std::to_string(pos));
    }
    if (pos + 12 + length > size) return truncated();
    if (first) {
      if (type != "IHDR" || length < 8) {
        return Status::Corrupt(name + ": corrupt PNG: its first chunk is not a header (IHDR)");
      }
      MPR_RETURN_IF_ERROR(
          CheckPixels(name, "PNG", Be32(b + pos + 8), Be32(b + pos + 12), max_pixels));
      first = false;
    }
    if (type == "IEND") return Status::Ok();
    pos += 12 + length;
  }
}

}  // namespace

Status CheckImageBytes(const std::string& name, const void* data, size_t size, int64_t max_pixels) {
  const auto* b = static_cast<const unsigned char*>(data);
  if (size >= 2 && b[0] == 0xFF && b[1] == 0xD8) {
    MPR_RETURN_IF_ERROR(CheckJpegComplete(name, data, size));
    return CheckJpegSize(name, b, size, max_pixels);
  }
  static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (size >= 8 && std::memcmp(b, kPng, 8) == 0) return CheckPng(name, b, size, max_pixels);
  return Status::Ok();
}

std::string UtcNowIso8601() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace mpr::map
