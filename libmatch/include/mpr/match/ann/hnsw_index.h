// Approximate nearest-neighbour search over one dense descriptor channel, for queries without a
// GNSS gate (city-scale maps, maps without positions): a hierarchical navigable small-world
// graph (HNSW; Malkov and Yashunin 2018), built and searched with FAISS's faiss::HNSW, over the
// channel's own rows (no copy of the rows: distances are computed on them by the same kernels as
// the exact search, L2 on float rows or on q8/q4 codes, Hamming on packed bytes, one mechanism
// for every storage and metric).
//
// Why not FAISS's own scalar-quantised HNSW (IndexHNSWSQ) for compact channels: it trains its
// own quantiser and keeps its own copy of the codes inside the index, so a q4 map would carry
// its rows twice, with codes that differ from the ones the exact search ranks; the graph built
// here links the map's own codes, so the candidates it returns are re-ranked on exactly the
// distances the exact compact search computes.
// The graph is stored in the map as plain arrays (map::AnnIndexData, checked by
// map::ValidateAnnIndex), never as a FAISS blob: FAISS's own deserialisers are not written for
// untrusted files.
//
// Why FAISS's HNSW (libfaiss-dev) and not hnswlib (libhnswlib-dev): faiss::HNSW keeps the links
// in public arrays separate from the vectors and takes any distance computer, so the rows stay
// where the map holds them (hnswlib stores a copy of every vector inside its graph, which would
// double a 1M-frame map) and the graph round-trips through our validated arrays.
//
// Ownership and threads: an HnswIndex refers to the channel's rows, which it does not own (the
// MapView that holds both keeps the channel alive and unchanged for the index's lifetime); it
// owns its links. Search is const and thread-safe given one HnswScratch per thread. Building
// uses OpenMP threads.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "mpr/map/core/route_map.h"
#include "mpr/map/core/status.h"
#include "mpr/match/descriptors/descriptor.h"

namespace mpr::match {

/// How a graph is built.
struct HnswBuildOptions {
  /// Links per frame on layers >= 1 (2*m on layer 0), 2..256. More: higher recall, a larger
  /// graph (about 4 * 2.1 * m bytes per frame) and a slower build.
  int m = 16;
  /// Beam width while linking a frame, 1..4096. More: a better graph, a slower build.
  int ef_construction = 80;
  /// Build threads, >= 0; 0 = OpenMP's default (all cores). With more than one thread the
  /// graph depends on scheduling (equally good, not bit-identical); 1 is reproducible.
  int threads = 0;
  /// Seed of the layer draws and of the insertion order (frames are inserted in a shuffled
  /// order within each layer, so a route's sequential order does not bias the graph).
  uint64_t seed = 20190;

  /// OK, or an InvalidArgument naming the field.
  Status Validate() const;
};

/// Builds the graph over `channel`'s rows. The channel must be dense (metric "l2" with float32
/// rows or q8/q4 codes, or "hamming" with uint8 rows) with >= 1 row and < 2^31 rows. Coded
/// rows are linked by the distance between their reconstructions (offset + scale * code) and
/// searched with the exact compact search's asymmetric distance (float query against the
/// codes), both computed on the stored codes: no decoded copy of the rows is made. The result
/// carries the channel's name and passes map::ValidateAnnIndex.
Result<map::AnnIndexData> BuildHnswIndex(const map::Channel& channel,
                                         const HnswBuildOptions& options = {});

/// Per-thread search state: visited marks for every frame (one byte per frame). Reusable for
/// any index over the same number of frames.
class HnswScratch {
 public:
  explicit HnswScratch(int64_t num_frames);
  ~HnswScratch();
  HnswScratch(HnswScratch&&) noexcept;
  HnswScratch& operator=(HnswScratch&&) noexcept;
  int64_t num_frames() const { return num_frames_; }

 private:
  friend class HnswIndex;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int64_t num_frames_ = 0;
};

/// A searchable graph over one channel's rows. See the file comment for ownership and threads.
class HnswIndex {
 public:
  /// Takes `graph` (its arrays are moved into the index, not copied) after checking it against
  /// `channel` with map::ValidateAnnIndex; `channel` must outlive the index unchanged.
  static Result<HnswIndex> Create(const map::Channel& channel, map::AnnIndexData graph);

  HnswIndex(HnswIndex&&) noexcept;
  HnswIndex& operator=(HnswIndex&&) noexcept;
  ~HnswIndex();

  /// The `ef` (1..4096) frames the graph search finds closest to `query` (the channel's f32
  /// or u8 member, `dimension` elements: the caller checks, as ChannelView::CheckDescriptor
  /// does), in increasing frame order, fewer if the map has fewer frames. The distances are
  /// the exact ones but the set may miss the true nearest frame: callers re-rank exactly
  /// (ChannelView::FindBestApprox). `scratch` must have num_frames() frames.
  Status Search(const Descriptor& query, int ef, HnswScratch* scratch,
                std::vector<int64_t>* frames) const;

  int64_t num_frames() const;
  int m() const;
  int ef_construction() const;
  int layers() const;  ///< max_level + 1.
  /// Memory of the links, bytes (the rows are the channel's).
  int64_t memory_bytes() const;

 private:
  struct Impl;
  explicit HnswIndex(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mpr::match
