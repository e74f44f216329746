#include "mpr/match/descriptors/gist.h"

#include "mpr/match/descriptors/json_params.h"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <map>
#include <mutex>

#include <opencv2/imgproc.hpp>

#include "descriptors/channel_extractor.h"

namespace mpr::match {

namespace {

constexpr double kPi = 3.14159265358979323846;

// FFTW's planner is not thread-safe (plan execution is); every plan of this file is made and
// destroyed under this lock.
std::mutex& PlannerMutex() {
  static std::mutex m;
  return m;
}

// fftwf_malloc'd buffer: FFTW's new-array execute functions need the alignment the plans were
// made with, which fftwf_malloc guarantees for every buffer.
template <typename T>
class FftwBuffer {
 public:
  explicit FftwBuffer(size_t n)
      : p_(static_cast<T*>(fftwf_malloc(sizeof(T) * std::max<size_t>(n, 1)))) {}
  ~FftwBuffer() { fftwf_free(p_); }
  FftwBuffer(const FftwBuffer&) = delete;
  FftwBuffer& operator=(const FftwBuffer&) = delete;
  T* get() const { return p_; }

 private:
  T* p_;
};

Status CheckRange(const char* name, double v, double lo, double hi, bool lo_open, bool hi_open) {
  const bool ok = std::isfinite(v) && (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  if (ok) return Status::Ok();
  return Status::InvalidArgument(
      std::string("gist.") + name + " must be in " + (lo_open ? "(" : "[") + std::to_string(lo) +
      ", " + std::to_string(hi) + (hi_open ? ")" : "]") + ", got " + std::to_string(v));
}

}  // namespace

// ----------------------------------------------------------------------------------------------
// Options

Status GistOptions::Validate() const {
  MPR_RETURN_IF_ERROR(CheckRange("internal_width", internal_width, 16, 1024, false, false));
  MPR_RETURN_IF_ERROR(CheckRange("internal_height", internal_height, 16, 1024, false, false));
  MPR_RETURN_IF_ERROR(CheckRange("padding", padding, 0, 256, false, false));
  if (padding >= std::min(internal_width, internal_height)) {
    return Status::InvalidArgument("gist.padding " + std::to_string(padding) +
                                   " must be smaller than the internal image size");
  }
  MPR_RETURN_IF_ERROR(CheckRange("num_scales", num_scales, 1, 8, false, false));
  MPR_RETURN_IF_ERROR(CheckRange("num_orientations", num_orientations, 1, 32, false, false));
  MPR_RETURN_IF_ERROR(CheckRange("grid", grid, 1, 16, false, false));
  if (grid > internal_width || grid > internal_height) {
    return Status::InvalidArgument("gist.grid " + std::to_string(grid) +
                                   " exceeds the internal image size");
  }
  MPR_RETURN_IF_ERROR(CheckRange("max_frequency", max_frequency, 0.0, 0.5, true, false));
  MPR_RETURN_IF_ERROR(CheckRange("scale_ratio", scale_ratio, 1.0, 16.0, true, false));
  MPR_RETURN_IF_ERROR(CheckRange("radial_sigma", radial_sigma, 0.0, 2.0, true, false));
  MPR_RETURN_IF_ERROR(CheckRange("angular_width", angular_width, 0.0, 4.0, true, false));
  MPR_RETURN_IF_ERROR(CheckRange("prefilter_cutoff", prefilter_cutoff, 0.0, 0.5, true, false));
  MPR_RETURN_IF_ERROR(CheckRange("contrast_epsilon", contrast_epsilon, 0.0, 1e6, true, false));
  MPR_RETURN_IF_ERROR(CheckRange("oversampling", oversampling, 1.0, 4.0, false, false));
  MPR_RETURN_IF_ERROR(CheckRange("support_threshold", support_threshold, 0.0, 0.1, false, false));
  MPR_RETURN_IF_ERROR(CheckRange("lattice_level", lattice_level, 0.0, 0.5, true, false));
  return depth_conversion.Validate();
}

nlohmann::json GistOptions::ToJson() const {
  return {{"internal_width", internal_width},
          {"internal_height", internal_height},
          {"padding", padding},
          {"num_scales", num_scales},
          {"num_orientations", num_orientations},
          {"grid", grid},
          {"max_frequency", max_frequency},
          {"scale_ratio", scale_ratio},
          {"radial_sigma", radial_sigma},
          {"angular_width", angular_width},
          {"prefilter_cutoff", prefilter_cutoff},
          {"contrast_epsilon", contrast_epsilon},
          {"decimate", decimate},
          {"oversampling", oversampling},
          {"support_threshold", support_threshold},
          {"lattice_level", lattice_level},
          {"depth_conversion", depth_conversion.ToJson()}};
}

Result<GistOptions> GistOptions::FromJson(const nlohmann::json& j) {
  GistOptions o;
  const ParamReader r(j, "gist");
  MPR_RETURN_IF_ERROR(r.CheckObject());
  MPR_RETURN_IF_ERROR(
      r.CheckKeys({"internal_width", "internal_height", "padding", "num_scales", "num_orientations",
                   "grid", "max_frequency", "scale_ratio", "radial_sigma", "angular_width",
                   "prefilter_cutoff", "contrast_epsilon", "oversampling", "support_threshold",
                   "lattice_level", "decimate", "depth_conversion"}));
  for (const auto& [key, field] :
       {std::pair<const char*, int*>{"internal_width", &o.internal_width},
        {"internal_height", &o.internal_height},
        {"padding", &o.padding},
        {"num_scales", &o.num_scales},
        {"num_orientations", &o.num_orientations},
        {"grid", &o.grid}}) {
    MPR_RETURN_IF_ERROR(r.Read(key, field));
  }
  for (const auto& [key, field] :
       {std::pair<const char*, double*>{"max_frequency", &o.max_frequency},
        {"scale_ratio", &o.scale_ratio},
        {"radial_sigma", &o.radial_sigma},
        {"angular_width", &o.angular_width},
        {"prefilter_cutoff", &o.prefilter_cutoff},
        {"contrast_epsilon", &o.contrast_epsilon},
        {"oversampling", &o.oversampling},
        {"support_threshold", &o.support_threshold},
        {"lattice_level", &o.lattice_level}}) {
    MPR_RETURN_IF_ERROR(r.Read(key, field));
  }
  MPR_RETURN_IF_ERROR(r.Read("decimate", &o.decimate));
  if (r.Has("depth_conversion")) {
    MPR_ASSIGN_OR_RETURN(o.depth_conversion, DepthConversion::FromJson(j.at("depth_conversion")));
  }
  MPR_RETURN_IF_ERROR(o.Validate());
  return o;
}

// ----------------------------------------------------------------------------------------------
// Filter bank

// Everything that depends only on the options: prefilter transfer function, Gabor filters as
// sparse gather lists onto their sample lattices, cell ranges, FFTW plans. Immutable after
// construction; shared by all Gist objects with equal options.
class GistFilterBank {
 public:
  explicit GistFilterBank(const GistOptions& o);
  ~GistFilterBank();
  GistFilterBank(const GistFilterBank&) = delete;
  GistFilterBank& operator=(const GistFilterBank&) = delete;

  // One FFT lattice (Mx x My samples, every dx-th column / dy-th row of the padded grid).
  struct Lattice {
    int mx = 0, my = 0, dx = 1, dy = 1;
    fftwf_plan plan = nullptr;  // c2c backward, my x mx, out of place.
    std::vector<int> col_begin, col_end, row_begin, row_end;  // Per cell, lattice indices.
  };
  // One Gabor filter: spectrum bins to multiply and fold into its lattice.
  struct Filter {
    int lattice = 0;
    // Bins taken directly from the half spectrum, then bins taken as the conjugate of their
    // mirror (u < 0): index into the half spectrum (ny x (nx/2+1)), index into the lattice
    // (my x mx), filter gain.
    // The gain includes a phase ramp that moves the lattice samples to the centres of the
    // d x d pixel blocks they stand for (midpoint rule for the cell means).
    std::vector<int32_t> src, dst, csrc, cdst;
    std::vector<std::complex<float>> gain, cgain;
  };

  const GistOptions& options() const { return o_; }
  int nx() const { return nx_; }
  int ny() const { return ny_; }
  int half() const { return nx_ / 2 + 1; }
  const std::vector<float>& lowpass() const { return lowpass_; }
  const std::vector<Lattice>& lattices() const { return lattices_; }
  const std::vector<Filter>& filters() const { return filters_; }
  fftwf_plan r2c() const { return r2c_; }
  fftwf_plan c2r() const { return c2r_; }
  size_t max_lattice() const { return max_lattice_; }

 private:
  int LatticeFor(int mx, int my, int dx, int dy);

  GistOptions o_;
  int nx_, ny_;
  std::vector<float> lowpass_;  // Prefilter Gaussian on the half spectrum.
  std::vector<Lattice> lattices_;
  std::vector<Filter> filters_;
  fftwf_plan r2c_ = nullptr, c2r_ = nullptr;
  size_t max_lattice_ = 0;
};

namespace {

// Sample spacings d such that n % d == 0 and every boundary is a multiple of d, largest first.
std::vector<int> AllowedSpacings(int n, const std::vector<int>& boundaries) {
  std::vector<int> out;
  for (int d = n; d >= 1; --d) {
    if (n % d != 0) continue;
    bool ok = true;
    for (int b : boundaries) ok = ok && (b % d == 0);
    if (ok) out.push_back(d);
  }
  return out;
}

// Cell boundaries (padded-grid coordinates) of a grid over `size` px after `pad` px.
std::vector<int> CellBoundaries(int size, int pad, int grid) {
  std::vector<int> b;
  for (int c = 0; c <= grid; ++c) b.push_back(pad + c * size / grid);
  return b;
}

}  // namespace

GistFilterBank::GistFilterBank(const GistOptions& o)
    : o_(o), nx_(o.internal_width + 2 * o.padding), ny_(o.internal_height + 2 * o.padding) {
  const int h = half();
  // Prefilter: L(f) = exp(-(f/s)^2), s = cutoff / sqrt(ln 2), f in cycles/pixel.
  const double s = o.prefilter_cutoff / std::sqrt(std::log(2.0));
  lowpass_.resize(static_cast<size_t>(ny_) * h);
  for (int v = 0; v < ny_; ++v) {
    const double fv = (v <= ny_ / 2 ? v : v - ny_) / static_cast<double>(ny_);
    for (int u = 0; u < h; ++u) {
      const double fu = u / static_cast<double>(nx_);
      lowpass_[static_cast<size_t>(v) * h + u] =
          static_cast<float>(std::exp(-(fu * fu + fv * fv) / (s * s)));
    }
  }

  const std::vector<int> bx = CellBoundaries(o.internal_width, o.padding, o.grid);
  const std::vector<int> by = CellBoundaries(o.internal_height, o.padding, o.grid);
  const std::vector<int> spacing_x = AllowedSpacings(nx_, bx);
  const std::vector<int> spacing_y = AllowedSpacings(ny_, by);

  std::vector<double> gain(static_cast<size_t>(nx_) * ny_);
  for (int sc = 0; sc < o.num_scales; ++sc) {
    const double fs = o.max_frequency / std::pow(o.scale_ratio, sc);
    for (int or_i = 0; or_i < o.num_orientations; ++or_i) {
      const double theta_o = or_i * kPi / o.num_orientations;
      const double sigma_t = o.angular_width * kPi / o.num_orientations;
      // Filter on the full grid, signed frequencies u in [-nx/2, nx/2), v in [-ny/2, ny/2).
      int umin = nx_, umax = -nx_, vmin = ny_, vmax = -ny_;
      for (int vi = 0; vi < ny_; ++vi) {
        const int v = vi - ny_ / 2;
        for (int ui = 0; ui < nx_; ++ui) {
          const int u = ui - nx_ / 2;
          const double fu = u / static_cast<double>(nx_), fv = v / static_cast<double>(ny_);
          const double f = std::sqrt(fu * fu + fv * fv);
          double dt = std::atan2(fv, fu) - theta_o;
          while (dt < -kPi) dt += 2 * kPi;
          while (dt >= kPi) dt -= 2 * kPi;
          const double r = f / fs - 1.0;
          const double g = std::exp(-r * r / (2 * o.radial_sigma * o.radial_sigma) -
                                    dt * dt / (2 * sigma_t * sigma_t));
          gain[static_cast<size_t>(vi) * nx_ + ui] = g;
          if (g >= o.lattice_level) {
            umin = std::min(umin, u), umax = std::max(umax, u);
            vmin = std::min(vmin, v), vmax = std::max(vmax, v);
          }
        }
      }
      // Lattice: the coarsest allowed one holding `oversampling` x the filter's extent.
      int dx = 1, dy = 1;
      if (o.decimate && umax >= umin) {
        const double need_x = o.oversampling * (umax - umin + 1);
        const double need_y = o.oversampling * (vmax - vmin + 1);
        for (int d : spacing_x) {
          if (nx_ / d >= need_x) {
            dx = d;
            break;
          }
        }
        for (int d : spacing_y) {
          if (ny_ / d >= need_y) {
            dy = d;
            break;
          }
        }
      }
      const int mx = nx_ / dx, my = ny_ / dy;
      // Lattice sample m stands for pixels [m*d, (m+1)*d): evaluate it at their centre.
      const double shift_x = 0.5 * (dx - 1), shift_y = 0.5 * (dy - 1);
      Filter filter;
      filter.lattice = LatticeFor(mx, my, dx, dy);
      for (int vi = 0; vi < ny_; ++vi) {
        const int v = vi - ny_ / 2;
        for (int ui = 0; ui < nx_; ++ui) {
          const int u = ui - nx_ / 2;
          const double g = gain[static_cast<size_t>(vi) * nx_ + ui];
          if (g <= o.support_threshold || g < 1e-12) continue;
          // Half-spectrum source: (u, v) itself if u >= 0 (u = -nx/2 is the same bin as
          // +nx/2 for even nx), else the conjugate of (-u, -v).
          int su = u, sv = v;
          bool conj = false;
          if (u < 0 && !(nx_ % 2 == 0 && u == -nx_ / 2)) su = -u, sv = -v, conj = true;
          if (su > nx_ / 2) continue;  // Cannot happen; guards odd sizes.
          if (u == -nx_ / 2) su = nx_ / 2;
          const int svi = ((sv % ny_) + ny_) % ny_;
          const int lu = ((u % mx) + mx) % mx, lv = ((v % my) + my) % my;
          const double phase =
              2 * kPi *
              (u * shift_x / static_cast<double>(nx_) + v * shift_y / static_cast<double>(ny_));
          const std::complex<float> gc(static_cast<float>(g * std::cos(phase)),
                                       static_cast<float>(g * std::sin(phase)));
          (conj ? filter.csrc : filter.src).push_back(svi * h + su);
          (conj ? filter.cdst : filter.dst).push_back(lv * mx + lu);
          (conj ? filter.cgain : filter.gain).push_back(gc);
        }
      }
      filters_.push_back(std::move(filter));
    }
  }

  std::lock_guard<std::mutex> lock(PlannerMutex());
  FftwBuffer<float> real(static_cast<size_t>(nx_) * ny_);
  FftwBuffer<fftwf_complex> spec(static_cast<size_t>(ny_) * h);
  // FFTW_ESTIMATE picks the plan without timing runs, so every process computes bit-identical
  // descriptors (FFTW_MEASURE may choose differently from run to run).
  r2c_ = fftwf_plan_dft_r2c_2d(ny_, nx_, real.get(), spec.get(), FFTW_ESTIMATE);
  c2r_ = fftwf_plan_dft_c2r_2d(ny_, nx_, spec.get(), real.get(), FFTW_ESTIMATE);
  for (Lattice& l : lattices_) {
    FftwBuffer<fftwf_complex> in(static_cast<size_t>(l.mx) * l.my);
    FftwBuffer<fftwf_complex> out(static_cast<size_t>(l.mx) * l.my);
    l.plan = fftwf_plan_dft_2d(l.my, l.mx, in.get(), out.get(), FFTW_BACKWARD, FFTW_ESTIMATE);
  }
}

int GistFilterBank::LatticeFor(int mx, int my, int dx, int dy) {
  for (size_t i = 0; i < lattices_.size(); ++i) {
    if (lattices_[i].mx == mx && lattices_[i].my == my) return static_cast<int>(i);
  }
  Lattice l;
  l.mx = mx, l.my = my, l.dx = dx, l.dy = dy;
  const std::vector<int> bx = CellBoundaries(o_.internal_width, o_.padding, o_.grid);
  const std::vector<int> by = CellBoundaries(o_.internal_height, o_.padding, o_.grid);
  for (int c = 0; c < o_.grid; ++c) {
    l.col_begin.push_back(bx[c] / dx), l.col_end.push_back(bx[c + 1] / dx);
    l.row_begin.push_back(by[c] / dy), l.row_end.push_back(by[c + 1] / dy);
  }
  max_lattice_ = std::max(max_lattice_, static_cast<size_t>(mx) * my);
  lattices_.push_back(std::move(l));
  return static_cast<int>(lattices_.size()) - 1;
}

GistFilterBank::~GistFilterBank() {
  std::lock_guard<std::mutex> lock(PlannerMutex());
  if (r2c_) fftwf_destroy_plan(r2c_);
  if (c2r_) fftwf_destroy_plan(c2r_);
  for (Lattice& l : lattices_) {
    if (l.plan) fftwf_destroy_plan(l.plan);
  }
}

namespace {

// Banks by options (JSON text): equal options share one bank across extractors and threads.
std::shared_ptr<const GistFilterBank> SharedBank(const GistOptions& o) {
  static std::mutex mutex;
  static std::map<std::string, std::weak_ptr<const GistFilterBank>> cache;
  nlohmann::json key = o.ToJson();
  key.erase("depth_conversion");  // Not used by the bank.
  const std::string k = key.dump();
  std::lock_guard<std::mutex> lock(mutex);
  if (auto it = cache.find(k); it != cache.end()) {
    if (auto bank = it->second.lock()) return bank;
  }
  auto bank = std::make_shared<const GistFilterBank>(o);
  cache[k] = bank;
  return bank;
}

}  // namespace

// ----------------------------------------------------------------------------------------------
// Gist

namespace {

struct Scratch {
  size_t n_real = 0, n_half = 0, n_lattice = 0;
  std::unique_ptr<FftwBuffer<float>> x, y;
  std::unique_ptr<FftwBuffer<fftwf_complex>> spec, tmp, lat_in, lat_out;
  void Reserve(size_t real, size_t half, size_t lattice) {
    if (real > n_real) {
      x = std::make_unique<FftwBuffer<float>>(real);
      y = std::make_unique<FftwBuffer<float>>(real);
      n_real = real;
    }
    if (half > n_half) {
      spec = std::make_unique<FftwBuffer<fftwf_complex>>(half);
      tmp = std::make_unique<FftwBuffer<fftwf_complex>>(half);
      n_half = half;
    }
    if (lattice > n_lattice) {
      lat_in = std::make_unique<FftwBuffer<fftwf_complex>>(lattice);
      lat_out = std::make_unique<FftwBuffer<fftwf_complex>>(lattice);
      n_lattice = lattice;
    }
  }
};

}  // namespace

Gist::Gist(const GistOptions& options, std::shared_ptr<const GistFilterBank> bank)
    : options_(options), bank_(std::move(bank)) {}

Result<std::unique_ptr<Gist>> Gist::Create(const GistOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  return std::unique_ptr<Gist>(new Gist(options, SharedBank(options)));
}

void Gist::ComputeInternal(const cv::Mat& grey_internal, float* out) const {
  const GistFilterBank& b = *bank_;
  const GistOptions& o = b.options();
  const int nx = b.nx(), ny = b.ny(), h = b.half();
  const size_t n_real = static_cast<size_t>(nx) * ny, n_half = static_cast<size_t>(ny) * h;
  const float inv_n = 1.0f / static_cast<float>(n_real);
  // Per-thread scratch, grown on demand: no allocation (and no page faults) per call.
  thread_local Scratch scratch;
  scratch.Reserve(n_real, n_half, b.max_lattice());
  FftwBuffer<float>& x = *scratch.x;
  FftwBuffer<float>& y = *scratch.y;
  FftwBuffer<fftwf_complex>& spec = *scratch.spec;
  FftwBuffer<fftwf_complex>& tmp = *scratch.tmp;
  FftwBuffer<fftwf_complex>& lat_in = *scratch.lat_in;
  FftwBuffer<fftwf_complex>& lat_out = *scratch.lat_out;

  // x = log(1 + I), mirror-padded, written straight into the FFT buffer.
  cv::Mat logi;
  cv::add(grey_internal, cv::Scalar(1.0), logi);
  cv::log(logi, logi);
  cv::Mat xm(ny, nx, CV_32FC1, x.get());
  cv::copyMakeBorder(logi, xm, o.padding, o.padding, o.padding, o.padding, cv::BORDER_REFLECT);
  CV_Assert(xm.data == reinterpret_cast<uchar*>(x.get()));

  const float* lp = b.lowpass().data();
  auto* s = reinterpret_cast<std::complex<float>*>(spec.get());
  auto* t = reinterpret_cast<std::complex<float>*>(tmp.get());
  // Whitening: y = x - lowpass(x).
  fftwf_execute_dft_r2c(b.r2c(), x.get(), spec.get());
  for (size_t i = 0; i < n_half; ++i) s[i] *= (1.0f - lp[i]) * inv_n;
  fftwf_execute_dft_c2r(b.c2r(), spec.get(), y.get());
  // Local contrast: z = y / (eps + sqrt(|lowpass(y^2)|)); z overwrites x.
  float* yv = y.get();
  float* xv = x.get();
  for (size_t i = 0; i < n_real; ++i) xv[i] = yv[i] * yv[i];
  fftwf_execute_dft_r2c(b.r2c(), xv, tmp.get());
  for (size_t i = 0; i < n_half; ++i) t[i] *= lp[i] * inv_n;
  fftwf_execute_dft_c2r(b.c2r(), tmp.get(), xv);
  const float eps = static_cast<float>(o.contrast_epsilon);
  for (size_t i = 0; i < n_real; ++i) xv[i] = yv[i] / (eps + std::sqrt(std::fabs(xv[i])));
  fftwf_execute_dft_r2c(b.r2c(), xv, spec.get());

  // Gabor responses on each filter's lattice, magnitudes averaged per cell.
  auto* li = reinterpret_cast<std::complex<float>*>(lat_in.get());
  auto* lo = reinterpret_cast<std::complex<float>*>(lat_out.get());
  const int g = o.grid;
  float* dst = out;
  for (const GistFilterBank::Filter& f : b.filters()) {
    const GistFilterBank::Lattice& l = b.lattices()[f.lattice];
    std::fill(li, li + static_cast<size_t>(l.mx) * l.my, std::complex<float>(0.0f, 0.0f));
    for (size_t k = 0, n = f.src.size(); k < n; ++k) li[f.dst[k]] += s[f.src[k]] * f.gain[k];
    for (size_t k = 0, n = f.csrc.size(); k < n; ++k) {
      li[f.cdst[k]] += std::conj(s[f.csrc[k]]) * f.cgain[k];
    }
    fftwf_execute_dft(l.plan, lat_in.get(), lat_out.get());
    for (int r = 0; r < g; ++r) {
      for (int c = 0; c < g; ++c) {
        double sum = 0.0;
        for (int yy = l.row_begin[r]; yy < l.row_end[r]; ++yy) {
          const std::complex<float>* row = lo + static_cast<size_t>(yy) * l.mx;
          float row_sum = 0.0f;  // |z| as sqrt(re^2 + im^2): hypot's overflow care is not needed.
          for (int xx = l.col_begin[c]; xx < l.col_end[c]; ++xx) {
            const float re = row[xx].real(), im = row[xx].imag();
            row_sum += std::sqrt(re * re + im * im);
          }
          sum += row_sum;
        }
        const int count = (l.row_end[r] - l.row_begin[r]) * (l.col_end[c] - l.col_begin[c]);
        *dst++ = count > 0 ? static_cast<float>(sum / count) : 0.0f;
      }
    }
  }
}

Status Gist::Compute(const cv::Mat& image, std::vector<float>* out) const {
  if (image.empty() || (image.type() != CV_8UC1 && image.type() != CV_8UC3)) {
    return Status::InvalidArgument(
        "GIST needs a CV_8UC1 or CV_8UC3 image, got " +
        (image.empty() ? std::string("an empty image") : cv::typeToString(image.type())));
  }
  if (image.cols < 8 || image.rows < 8) {
    return Status::InvalidArgument("GIST: image " + std::to_string(image.cols) + "x" +
                                   std::to_string(image.rows) + " is smaller than 8x8");
  }
  const cv::Size internal(options_.internal_width, options_.internal_height);
  cv::Mat f;
  image.convertTo(f, CV_32F);
  cv::Mat small;
  const bool shrink = internal.width <= image.cols && internal.height <= image.rows;
  cv::resize(f, small, internal, 0, 0, shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  const int per = options_.ValuesPerChannel();
  out->resize(static_cast<size_t>(per) * image.channels());
  if (image.channels() == 1) {
    ComputeInternal(small, out->data());
  } else {
    cv::Mat planes[3];
    cv::split(small, planes);
    for (int c = 0; c < 3; ++c) ComputeInternal(planes[c], out->data() + c * per);
  }
  return Status::Ok();
}

// ----------------------------------------------------------------------------------------------
// Extractor

namespace {

class GistExtractor final : public ChannelExtractor {
 public:
  GistExtractor(const ChannelName& channel, std::unique_ptr<Gist> gist, const KindFacts& facts,
                const ExtractorContext& context)
      : ChannelExtractor(channel, facts, context), gist_(std::move(gist)) {}

  int64_t dimension() const override {
    return static_cast<int64_t>(gist_->options().ValuesPerChannel()) *
           (modality() == Modality::kColor ? 3 : 1);
  }
  nlohmann::json params() const override {
    nlohmann::json j = gist_->options().ToJson();
    if (modality() != Modality::kDepth) j.erase("depth_conversion");
    return j;
  }

  Status Extract(const cv::Mat& image, Descriptor* out) const override {
    MPR_RETURN_IF_ERROR(CheckInput(image));
    Status s;
    out->u8.clear();
    out->bow.clear();
    if (modality() == Modality::kColor) {
      s = gist_->Compute(image, &out->f32);
    } else {
      s = gist_->Compute(ToDescribable8Bit(image, modality(), gist_->options().depth_conversion),
                         &out->f32);
    }
    return s.ok() ? s : s.WithContext(channel());
  }

 private:
  std::unique_ptr<Gist> gist_;
};

}  // namespace

Result<std::unique_ptr<Extractor>> CreateGistExtractor(const ChannelName& channel,
                                                       const nlohmann::json& params,
                                                       const ExtractorContext& context) {
  MPR_ASSIGN_OR_RETURN(const KindFacts* facts, FindKind("gist"));
  MPR_ASSIGN_OR_RETURN(GistOptions options, GistOptions::FromJson(params));
  MPR_ASSIGN_OR_RETURN(std::unique_ptr<Gist> gist, Gist::Create(options));
  return std::unique_ptr<Extractor>(new GistExtractor(channel, std::move(gist), *facts, context));
}

}  // namespace mpr::match
