// Private RAII layer over the HDF5 C API (conventions.md: HighFive-style).
//
// - Every HDF5 handle is owned by a move-only object and closed in its destructor; no raw
//   hid_t appears in this header, so none escapes the layer.
// - HDF5's automatic error printing to stderr is silenced (ErrorSilencer) for the duration of
//   every call made through the layer.
// - Every failing HDF5 call becomes a Status naming the file, the object path and the
//   operation, followed by the messages of the HDF5 error stack (innermost first).
// - The HDF5 library is used under one process-wide recursive lock (Lock); public map I/O
//   functions hold it for their whole duration.
//
// Only the map reader, writer and upgrade code use this; nothing in a public header does.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"

namespace mpr::map::h5 {

/// Turns HDF5's own shutdown at process exit off (H5dont_atexit): for programs that own their
/// process, called before any other HDF5 use (see map_reader.h, SkipHdf5ShutdownAtExit).
void DisableShutdownAtExit();

/// Holds the process-wide HDF5 lock (recursive) and silences HDF5's stderr printing while
/// alive. Construct one at the top of every public entry point that touches HDF5.
class Lock {
 public:
  Lock();
  ~Lock();
  Lock(const Lock&) = delete;
  Lock& operator=(const Lock&) = delete;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Element types a dataset or attribute may hold.
enum class DType { kFloat64, kFloat32, kInt64, kInt32, kUint32, kUint8, kString, kOther };

/// "float64", "int32", "string", ...
const char* DTypeName(DType type);

/// Shape and element type of a stored dataset.
struct DatasetInfo {
  DType dtype = DType::kOther;
  std::vector<uint64_t> dims;  ///< Current extent per dimension (empty for a scalar).
  bool chunked = false;
  std::vector<uint64_t> chunk_dims;
  bool deflate = false;
  bool shuffle = false;
  bool fletcher32 = false;

  uint64_t num_elements() const;
};

/// Storage of a numeric dataset written with WriteArray.
struct ArrayOptions {
  /// Chunked (row chunks, first dimension extendible to unlimited), shuffle + deflate +
  /// Fletcher32. false: contiguous, no filters.
  bool compressed = true;
  int deflate_level = 4;                  ///< 0..9.
  uint64_t target_chunk_bytes = 1 << 18;  ///< Approximate chunk size, bytes (> 0).
};

class Handle;  // Owns one hid_t; defined in h5.cc.
class Group;

/// A dataset created with its final shape (Group::CreateArray / CreateStrings) and filled block
/// of rows by block of rows (hyperslab writes), so that a large array never has to be held
/// whole in memory. The stored result (type, chunking, filters) is exactly what WriteArray /
/// WriteStrings would have written for the same values. Rows never written read as zeros
/// (empty strings). Move-only; keeps the file open while alive.
class RowWriter {
 public:
  RowWriter();
  ~RowWriter();
  RowWriter(RowWriter&&) noexcept;
  RowWriter& operator=(RowWriter&&) noexcept;

  /// Rows (first-dimension extent) of the dataset.
  uint64_t rows() const { return dims_.empty() ? 0 : dims_[0]; }
  /// Writes rows [first_row, first_row + count) from row-major `data` (count x the other
  /// dimensions). The element type must be the dataset's (kInternal otherwise); rows outside
  /// the dataset are kInternal.
  Status Write(uint64_t first_row, uint64_t count, const double* data);
  Status Write(uint64_t first_row, uint64_t count, const float* data);
  Status Write(uint64_t first_row, uint64_t count, const int64_t* data);
  Status Write(uint64_t first_row, uint64_t count, const int32_t* data);
  Status Write(uint64_t first_row, uint64_t count, const uint32_t* data);
  Status Write(uint64_t first_row, uint64_t count, const uint8_t* data);
  /// String dataset: writes values.size() rows from first_row. A string longer than the
  /// dataset's width or holding a NUL is kInvalidArgument naming the row.
  Status WriteStrings(uint64_t first_row, const std::vector<std::string>& values);

 private:
  friend class Group;
  template <typename T>
  Status WriteImpl(uint64_t first_row, uint64_t count, const T* data);
  std::shared_ptr<Handle> dataset_;
  DType dtype_ = DType::kOther;
  std::vector<uint64_t> dims_;
  size_t string_width_ = 0;
  std::string where_;
};

/// A group (or the root group) of an open file. Cheap to move; keeps the file open.
class Group {
 public:
  Group();
  ~Group();
  Group(Group&&) noexcept;
  Group& operator=(Group&&) noexcept;

  /// Absolute path inside the file, e.g. "/channels/gist/color".
  const std::string& path() const { return path_; }
  /// File path (for messages).
  const std::string& file() const { return file_; }
  /// "<file>: <path>/<child>" for error messages.
  std::string Where(const std::string& child = "") const;

  // --- Structure --------------------------------------------------------------------------
  /// True if a link named `name` (relative, may contain '/') exists and resolves.
  bool Has(const std::string& name) const;
  bool HasGroup(const std::string& name) const;
  bool HasDataset(const std::string& name) const;
  bool HasAttribute(const std::string& name) const;
  Result<Group> OpenGroup(const std::string& name) const;
  /// Creates a group (intermediate groups are created too).
  Result<Group> CreateGroup(const std::string& name);
  /// Names of the direct children (groups and datasets), in name order.
  Result<std::vector<std::string>> ChildNames() const;
  /// Names of the attributes, in name order.
  Result<std::vector<std::string>> AttributeNames() const;
  /// Renames a link within this group (both names relative to this group).
  Status Move(const std::string& from, const std::string& to);
  /// Removes a link (the space is not reclaimed; used by in-memory upgrades).
  Status Remove(const std::string& name);

  // --- Scalar attributes (an existing attribute of that name is replaced) ------------------
  // String attributes are fixed-length UTF-8 (NUL-padded); a NUL inside is kInvalidArgument.
  Status WriteAttribute(const std::string& name, int32_t value);
  Status WriteAttribute(const std::string& name, int64_t value);
  Status WriteAttribute(const std::string& name, double value);
  Status WriteAttribute(const std::string& name, const std::string& value);
  Status WriteAttribute(const std::string& name, const char* value) {
    return WriteAttribute(name, std::string(value));
  }
  /// Reads a scalar attribute of exactly that type (int32 also accepts any stored integer type
  /// that fits; float64 accepts float32). Missing attribute: kCorrupt naming it.
  Result<int32_t> ReadInt32Attribute(const std::string& name) const;
  Result<int64_t> ReadInt64Attribute(const std::string& name) const;
  Result<double> ReadDoubleAttribute(const std::string& name) const;
  Result<std::string> ReadStringAttribute(const std::string& name) const;
  /// Element type and dims of an attribute.
  Result<DatasetInfo> AttributeInfo(const std::string& name) const;

  // --- Datasets ---------------------------------------------------------------------------
  /// Writes a numeric dataset of shape `dims` (row-major `data`, product(dims) elements).
  /// Zero-size extents are allowed (compressed datasets are then chunked with an unlimited
  /// first dimension, which every HDF5 reader handles).
  Status WriteArray(const std::string& name, const std::vector<uint64_t>& dims, const double* data,
                    const ArrayOptions& options = {});
  Status WriteArray(const std::string& name, const std::vector<uint64_t>& dims, const float* data,
                    const ArrayOptions& options = {});
  Status WriteArray(const std::string& name, const std::vector<uint64_t>& dims, const int64_t* data,
                    const ArrayOptions& options = {});
  Status WriteArray(const std::string& name, const std::vector<uint64_t>& dims, const int32_t* data,
                    const ArrayOptions& options = {});
  Status WriteArray(const std::string& name, const std::vector<uint64_t>& dims,
                    const uint32_t* data, const ArrayOptions& options = {});
  Status WriteArray(const std::string& name, const std::vector<uint64_t>& dims, const uint8_t* data,
                    const ArrayOptions& options = {});
  /// Writes a 1-D dataset of fixed-length UTF-8 strings (NUL-padded to the longest, at least
  /// 1 byte), chunked with deflate + Fletcher32 like numeric arrays. A string containing a NUL
  /// character is kInvalidArgument (it could not be read back).
  Status WriteStrings(const std::string& name, const std::vector<std::string>& values);
  /// Creates a numeric dataset of element type `dtype` (a numeric DType) and final shape `dims`
  /// (rank >= 1) with WriteArray's storage, to be filled through the returned RowWriter.
  Result<RowWriter> CreateArray(const std::string& name, DType dtype,
                                const std::vector<uint64_t>& dims,
                                const ArrayOptions& options = {});
  /// Creates a 1-D fixed-length string dataset of `count` rows, `width` bytes per string (the
  /// longest string to be written; at least 1), stored as WriteStrings stores it.
  Result<RowWriter> CreateStrings(const std::string& name, uint64_t count, size_t width);

  Result<DatasetInfo> DatasetInfoOf(const std::string& name) const;
  /// Reads a whole numeric dataset. The stored element type must be exactly T's (kCorrupt
  /// naming the dataset and both types otherwise); `dims` receives the shape. A checksum or
  /// decompression failure is kCorrupt naming the dataset.
  Status ReadArray(const std::string& name, std::vector<double>* out,
                   std::vector<uint64_t>* dims) const;
  Status ReadArray(const std::string& name, std::vector<float>* out,
                   std::vector<uint64_t>* dims) const;
  Status ReadArray(const std::string& name, std::vector<int64_t>* out,
                   std::vector<uint64_t>* dims) const;
  Status ReadArray(const std::string& name, std::vector<int32_t>* out,
                   std::vector<uint64_t>* dims) const;
  Status ReadArray(const std::string& name, std::vector<uint32_t>* out,
                   std::vector<uint64_t>* dims) const;
  Status ReadArray(const std::string& name, std::vector<uint8_t>* out,
                   std::vector<uint64_t>* dims) const;
  /// Reads rows [first_row, first_row + count) of a numeric dataset (all of its other
  /// dimensions) into `out`; `dims` receives the whole dataset's shape. Element type as
  /// ReadArray; rows outside the dataset are kCorrupt naming it and the extent.
  Status ReadRows(const std::string& name, uint64_t first_row, uint64_t count,
                  std::vector<float>* out, std::vector<uint64_t>* dims) const;
  Status ReadRows(const std::string& name, uint64_t first_row, uint64_t count,
                  std::vector<uint8_t>* out, std::vector<uint64_t>* dims) const;
  Status ReadRows(const std::string& name, uint64_t first_row, uint64_t count,
                  std::vector<uint32_t>* out, std::vector<uint64_t>* dims) const;
  Status ReadRows(const std::string& name, uint64_t first_row, uint64_t count,
                  std::vector<int64_t>* out, std::vector<uint64_t>* dims) const;
  Status ReadRows(const std::string& name, uint64_t first_row, uint64_t count,
                  std::vector<int32_t>* out, std::vector<uint64_t>* dims) const;
  Status ReadRows(const std::string& name, uint64_t first_row, uint64_t count,
                  std::vector<double>* out, std::vector<uint64_t>* dims) const;
  /// Reads a 1-D string dataset (variable- or fixed-length).
  Result<std::vector<std::string>> ReadStrings(const std::string& name) const;
  /// Rows [first_row, first_row + count) of a 1-D string dataset; `rows` (if not null)
  /// receives the dataset's length. Rows outside it are kCorrupt naming it and the extent.
  Result<std::vector<std::string>> ReadStringRows(const std::string& name, uint64_t first_row,
                                                  uint64_t count, uint64_t* rows = nullptr) const;

 private:
  friend class File;
  /// The group at absolute `path` of `file`, through its open group handle.
  Group(std::shared_ptr<Handle> handle, std::string file, std::string path, bool verify_checksums);
  template <typename T>
  Status WriteArrayImpl(const std::string& name, const std::vector<uint64_t>& dims, const T* data,
                        const ArrayOptions& options);
  template <typename T>
  Status ReadRowsImpl(const std::string& name, uint64_t first_row, uint64_t count,
                      std::vector<T>* out, std::vector<uint64_t>* dims) const;
  template <typename T>
  Status ReadArrayImpl(const std::string& name, std::vector<T>* out,
                       std::vector<uint64_t>* dims) const;
  std::shared_ptr<Handle> handle_;
  std::string file_;
  std::string path_;
  bool verify_checksums_ = true;
};

/// An open HDF5 file. Move-only; closed (and flushed) by Close() or the destructor.
class File {
 public:
  enum class Mode { kReadOnly, kReadWrite };

  File();
  ~File();
  File(File&&) noexcept;
  File& operator=(File&&) noexcept;

  /// Opens an existing file. Missing file: kNotFound; not HDF5 or unreadable superblock
  /// (e.g. truncated): kCorrupt; both naming the path. `verify_checksums` controls Fletcher32
  /// verification on every read through this file.
  static Result<File> Open(const std::string& path, Mode mode, bool verify_checksums = true);
  /// Loads the file's bytes and opens them as a writable in-memory file (core driver, no
  /// backing store): changes never reach the disk. Used to upgrade old layouts in place.
  static Result<File> OpenInMemoryCopy(const std::string& path, bool verify_checksums = true);
  /// Creates (truncates) a file.
  static Result<File> Create(const std::string& path);

  const std::string& path() const { return path_; }
  Group Root() const;
  /// Flushes and closes; reports errors (the destructor ignores them).
  Status Close();

 private:
  /// The file at `path`, through its open file handle.
  File(std::shared_ptr<Handle> handle, std::string path, bool verify_checksums);
  std::shared_ptr<Handle> handle_;
  std::string path_;
  bool verify_checksums_ = true;
};

}  // namespace mpr::map::h5
