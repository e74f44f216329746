#include "mpr/match/ann/hnsw_index.h"

#include <faiss/impl/AuxIndexStructures.h>
#include <faiss/impl/DistanceComputer.h>
#include <faiss/impl/HNSW.h>
#include <faiss/utils/Heap.h>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <limits>
#include <random>
#include <string>
#include <utility>

#include "mpr/map/core/channel_storage.h"
#include "mpr/map/core/rows_digest.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/match/descriptors/distance.h"

namespace mpr::match {
namespace {

constexpr int kMaxEf = 4096;

// Exact distances on the channel's rows, as faiss::HNSW wants them (smaller is closer): the
// squared L2 distance on float rows, the same on q8/q4 codes as the exact search computes it
// (ChannelView::SquaredL2ToRow: the query minus the channel's offsets against scale * code),
// the Hamming bit count on packed bytes (exact in a float). The query is a row of the channel
// while building (a coded row enters as its reconstruction minus the offsets, scale * code,
// so building measures the distance between reconstructions), the query descriptor while
// searching; faiss's float-vector entry point (set_query) is never used.
class RowDistance final : public faiss::DistanceComputer {
 public:
  explicit RowDistance(const map::Channel& c)
      : l2_(c.metric == "l2"),
        q_(c.quantization),
        dim_(static_cast<size_t>(c.dimension)),
        row_bytes_(static_cast<size_t>(map::RowBytes(c))),
        f32_(c.f32.data()),
        u8_(c.u8.data()),
        scale_(c.quant_scale.data()),
        offset_(c.quant_offset.data()) {
    if (q_ != map::Quantization::kNone) {
      query_.resize(dim_);
      other_.resize(dim_);
    }
  }

  void SetQueryRow(idx_t i) {
    if (q_ != map::Quantization::kNone) {
      Reconstruct(i, query_.data());
      qf_ = query_.data();
      return;
    }
    qf_ = l2_ ? f32_ + static_cast<size_t>(i) * dim_ : nullptr;
    qb_ = l2_ ? nullptr : u8_ + static_cast<size_t>(i) * dim_;
  }
  void SetQuery(const Descriptor& d) {
    if (q_ != map::Quantization::kNone) {
      for (size_t k = 0; k < dim_; ++k) query_[k] = d.f32[k] - offset_[k];
      qf_ = query_.data();
      return;
    }
    qf_ = l2_ ? d.f32.data() : nullptr;
    qb_ = l2_ ? nullptr : d.u8.data();
  }

  void set_query(const float* x) override { qf_ = x; }
  float operator()(idx_t i) override { return ToRow(qf_, qb_, i); }
  float symmetric_dis(idx_t i, idx_t j) override {
    if (q_ != map::Quantization::kNone) {
      Reconstruct(i, other_.data());
      return ToRow(other_.data(), nullptr, j);
    }
    const size_t a = static_cast<size_t>(i) * dim_;
    return ToRow(l2_ ? f32_ + a : nullptr, l2_ ? nullptr : u8_ + a, j);
  }

 private:
  // Distance of the prepared float query `qf` (or the bytes `qb`) to row j.
  float ToRow(const float* qf, const uint8_t* qb, idx_t j) const {
    const size_t row = static_cast<size_t>(j);
    switch (q_) {
      case map::Quantization::kQ8:
        return SquaredL2DistanceQ8(qf, scale_, u8_ + row * row_bytes_, dim_);
      case map::Quantization::kQ4:
        return SquaredL2DistanceQ4(qf, scale_, u8_ + row * row_bytes_, dim_);
      case map::Quantization::kNone:
        break;
    }
    return l2_ ? SquaredL2Distance(qf, f32_ + row * dim_, dim_)
               : static_cast<float>(HammingDistance(qb, u8_ + row * dim_, dim_));
  }
  // scale * code of coded row i (its reconstruction minus the offsets).
  void Reconstruct(idx_t i, float* out) const {
    const uint8_t* codes = u8_ + static_cast<size_t>(i) * row_bytes_;
    for (size_t k = 0; k < dim_; ++k) {
      out[k] = scale_[k] * static_cast<float>(map::CodeAt(codes, static_cast<int64_t>(k), q_));
    }
  }

  bool l2_;
  map::Quantization q_;
  size_t dim_, row_bytes_;
  const float* f32_;
  const uint8_t* u8_;
  const float* scale_;
  const float* offset_;
  std::vector<float> query_, other_;  // coded channels: the prepared query, a second row
  const float* qf_ = nullptr;
  const uint8_t* qb_ = nullptr;
};

Status CheckIndexable(const map::Channel& c) {
  const std::string where = "ann: channel '" + c.name + "': ";
  const bool dense_l2 =
      c.metric == "l2" && (c.quantized() ? c.element_type == map::ElementType::kUint8
                                         : c.element_type == map::ElementType::kFloat32);
  if (c.sparse() || !(dense_l2 || (c.metric == "hamming" &&
                                   c.element_type == map::ElementType::kUint8 && !c.quantized()))) {
    return Status::InvalidArgument(where + "only dense l2 (float32 rows or q8/q4 codes) or " +
                                   "hamming (uint8) channels can be indexed, not metric " +
                                   c.metric);
  }
  if (c.quantized()) {
    const size_t dim = static_cast<size_t>(c.dimension);
    if (c.quant_scale.size() != dim || c.quant_offset.size() != dim ||
        c.u8.size() != static_cast<size_t>(c.num_rows()) * static_cast<size_t>(map::RowBytes(c))) {
      return Status::InvalidArgument(where + "its codes or quantisation parameters do not fit " +
                                     "its dimension " + std::to_string(c.dimension));
    }
  }
  const int64_t rows = c.num_rows();
  if (rows < 1 || rows > std::numeric_limits<int32_t>::max()) {
    return Status::InvalidArgument(where + std::to_string(rows) + " rows cannot be indexed");
  }
  return Status::Ok();
}

// faiss::HNSW's layout table for `layers` layers: 2m links on layer 0, m above (what
// set_default_probas gives, extended to every stored layer).
std::vector<int> CumulativeLinks(int m, int layers) {
  std::vector<int> cum(static_cast<size_t>(layers) + 1, 0);
  for (int l = 0; l < layers; ++l) cum[l + 1] = cum[l] + (l == 0 ? 2 * m : m);
  return cum;
}

}  // namespace

Status HnswBuildOptions::Validate() const {
  if (m < 2 || m > 256) {
    return Status::InvalidArgument("ann m = " + std::to_string(m) + " must be in 2..256");
  }
  if (ef_construction < 1 || ef_construction > kMaxEf) {
    return Status::InvalidArgument("ann ef_construction = " + std::to_string(ef_construction) +
                                   " must be in 1.." + std::to_string(kMaxEf));
  }
  if (threads < 0) {
    return Status::InvalidArgument("ann threads = " + std::to_string(threads) + " must be >= 0");
  }
  return Status::Ok();
}

Result<map::AnnIndexData> BuildHnswIndex(const map::Channel& channel,
                                         const HnswBuildOptions& options) {
  MPR_RETURN_IF_ERROR(options.Validate());
  MPR_RETURN_IF_ERROR(CheckIndexable(channel));
  try {
    const int64_t n = channel.num_rows();
    faiss::HNSW h(options.m);
    h.efConstruction = options.ef_construction;
    h.rng = faiss::RandomGenerator(static_cast<int64_t>(options.seed & 0x7fffffffffffffffULL));
    const int max_level = h.prepare_level_tab(static_cast<size_t>(n), false);
    // Highest layers first, shuffled within a layer (as faiss::IndexHNSW::add does).
    std::vector<std::vector<int32_t>> by_level(static_cast<size_t>(max_level) + 1);
    for (int64_t i = 0; i < n; ++i) by_level[h.levels[i] - 1].push_back(static_cast<int32_t>(i));
    std::mt19937_64 rng(options.seed);
    std::vector<omp_lock_t> locks(static_cast<size_t>(n));
    for (omp_lock_t& l : locks) omp_init_lock(&l);
    const int threads = options.threads > 0 ? options.threads : omp_get_max_threads();
    std::atomic<bool> failed{false};
    std::string failure;
    for (int level = max_level; level >= 0; --level) {
      std::vector<int32_t>& ids = by_level[static_cast<size_t>(level)];
      std::shuffle(ids.begin(), ids.end(), rng);
      const int64_t count = static_cast<int64_t>(ids.size());
#pragma omp parallel num_threads(threads)
      {
        faiss::VisitedTable vt(static_cast<int>(n));
        RowDistance dis(channel);
#pragma omp for schedule(dynamic, 64)
        for (int64_t k = 0; k < count; ++k) {
          if (failed.load(std::memory_order_relaxed)) continue;
          try {
            dis.SetQueryRow(ids[static_cast<size_t>(k)]);
            h.add_with_locks(dis, level, ids[static_cast<size_t>(k)], locks, vt);
          } catch (const std::exception& e) {
#pragma omp critical(mpr_hnsw_failure)
            failure = e.what();
            failed = true;
          }
        }
      }
    }
    for (omp_lock_t& l : locks) omp_destroy_lock(&l);
    if (failed)
      return Status::Internal("ann: building the graph of " + channel.name + ": " + failure);
    map::AnnIndexData d;
    d.channel = channel.name;
    d.rows_sha256 = map::ChannelRowsSha256(channel);  // The rows the graph is built over.
    d.method = "hnsw";
    d.m = options.m;
    d.ef_construction = options.ef_construction;
    d.max_level = h.max_level;
    d.entry_point = h.entry_point;
    d.levels.assign(h.levels.begin(), h.levels.end());
    d.offsets.assign(h.offsets.begin(), h.offsets.end());
    d.neighbors = std::move(h.neighbors);
    return d;
  } catch (const std::exception& e) {
    return Status::Internal("ann: building the graph of " + channel.name + ": " + e.what());
  }
}

// ---------------------------------------------------------------------------------------------

struct HnswScratch::Impl {
  explicit Impl(int64_t n) : visited(static_cast<int>(n)) {}
  faiss::VisitedTable visited;
};

HnswScratch::HnswScratch(int64_t num_frames)
    : impl_(std::make_unique<Impl>(std::max<int64_t>(num_frames, 1))), num_frames_(num_frames) {}
HnswScratch::~HnswScratch() = default;
HnswScratch::HnswScratch(HnswScratch&&) noexcept = default;
HnswScratch& HnswScratch::operator=(HnswScratch&&) noexcept = default;

struct HnswIndex::Impl {
  const map::Channel* channel = nullptr;
  faiss::HNSW hnsw;
  int m = 0;
  int ef_construction = 0;
};

HnswIndex::HnswIndex(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
HnswIndex::HnswIndex(HnswIndex&&) noexcept = default;
HnswIndex& HnswIndex::operator=(HnswIndex&&) noexcept = default;
HnswIndex::~HnswIndex() = default;

Result<HnswIndex> HnswIndex::Create(const map::Channel& channel, map::AnnIndexData graph) {
  MPR_RETURN_IF_ERROR(CheckIndexable(channel));
  MPR_RETURN_IF_ERROR(map::ValidateAnnIndex(graph, channel, channel.num_rows()));
  try {
    auto impl = std::make_unique<Impl>();
    impl->channel = &channel;
    impl->m = graph.m;
    impl->ef_construction = graph.ef_construction;
    faiss::HNSW& h = impl->hnsw;
    h = faiss::HNSW(graph.m);
    h.cum_nneighbor_per_level = CumulativeLinks(graph.m, graph.max_level + 1);
    h.levels.assign(graph.levels.begin(), graph.levels.end());
    h.offsets.assign(graph.offsets.begin(), graph.offsets.end());
    h.neighbors = std::move(graph.neighbors);
    h.entry_point = graph.entry_point;
    h.max_level = graph.max_level;
    h.efConstruction = graph.ef_construction;
    return HnswIndex(std::move(impl));
  } catch (const std::exception& e) {
    return Status::Internal("ann: loading the graph of " + channel.name + ": " + e.what());
  }
}

Status HnswIndex::Search(const Descriptor& query, int ef, HnswScratch* scratch,
                         std::vector<int64_t>* frames) const {
  frames->clear();
  if (ef < 1 || ef > kMaxEf) {
    return Status::InvalidArgument("ann: ef_search = " + std::to_string(ef) + " must be in 1.." +
                                   std::to_string(kMaxEf));
  }
  if (scratch == nullptr || scratch->num_frames() != num_frames()) {
    return Status::InvalidArgument("ann: the search scratch is not sized for " +
                                   std::to_string(num_frames()) + " frames");
  }
  const map::Channel& c = *impl_->channel;
  const size_t dim = static_cast<size_t>(c.dimension);
  if ((c.metric == "l2" && query.f32.size() != dim) ||
      (c.metric != "l2" && query.u8.size() != dim)) {
    return Status::InvalidArgument("ann: the query does not have channel " + c.name + "'s " +
                                   std::to_string(dim) + " elements");
  }
  try {
    RowDistance dis(c);
    dis.SetQuery(query);
    std::vector<faiss::HNSW::idx_t> ids(static_cast<size_t>(ef));
    std::vector<float> dist(static_cast<size_t>(ef));
    faiss::maxheap_heapify(static_cast<size_t>(ef), dist.data(), ids.data());
    faiss::SearchParametersHNSW params;
    params.efSearch = ef;
    impl_->hnsw.search(dis, ef, ids.data(), dist.data(), scratch->impl_->visited, &params);
    for (faiss::HNSW::idx_t id : ids) {
      if (id >= 0) frames->push_back(static_cast<int64_t>(id));
    }
    std::sort(frames->begin(), frames->end());
    frames->erase(std::unique(frames->begin(), frames->end()), frames->end());
    return Status::Ok();
  } catch (const std::exception& e) {
    return Status::Internal("ann: searching " + c.name + ": " + e.what());
  }
}

int64_t HnswIndex::num_frames() const { return static_cast<int64_t>(impl_->hnsw.levels.size()); }
int HnswIndex::m() const { return impl_->m; }
int HnswIndex::ef_construction() const { return impl_->ef_construction; }
int HnswIndex::layers() const { return impl_->hnsw.max_level + 1; }
int64_t HnswIndex::memory_bytes() const {
  const faiss::HNSW& h = impl_->hnsw;
  return static_cast<int64_t>(h.levels.size() * sizeof(int) + h.offsets.size() * sizeof(size_t) +
                              h.neighbors.size() * sizeof(faiss::HNSW::storage_idx_t));
}

}  // namespace mpr::match
