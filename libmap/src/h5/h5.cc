#include "h5/h5.h"

#include <hdf5.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <mutex>
#include <sstream>
#include <utility>

#include "mpr/map/core/enum_names.h"
#include "mpr/map/core/file_util.h"

namespace mpr::map::h5 {

// ---------------------------------------------------------------------------------------------
// Lock and error silencing.

namespace {

std::recursive_mutex& GlobalMutex() {
  static std::recursive_mutex mutex;
  return mutex;
}

// Turns HDF5's automatic error printing off for this thread while alive (HDF5 error stacks are
// per thread in a thread-safe build), restoring the previous handler afterwards.
class ErrorSilencer {
 public:
  ErrorSilencer() {
    H5Eget_auto2(H5E_DEFAULT, &func_, &data_);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~ErrorSilencer() { H5Eset_auto2(H5E_DEFAULT, func_, data_); }
  ErrorSilencer(const ErrorSilencer&) = delete;
  ErrorSilencer& operator=(const ErrorSilencer&) = delete;

 private:
  H5E_auto2_t func_ = nullptr;
  void* data_ = nullptr;
};

}  // namespace

void DisableShutdownAtExit() {
  // HDF5 1.10 crashes in its exit-time shutdown (H5F__close_cb) on a file whose close failed,
  // e.g. when the disk filled while a map was written: the tool had reported the error, kept
  // the old output and removed the temporary file, then died with SIGSEGV instead of exit 1.
  // Only valid before the library's first use; a later call changes nothing.
  H5dont_atexit();
}

struct Lock::Impl {
  std::unique_lock<std::recursive_mutex> lock{GlobalMutex()};
  ErrorSilencer silencer;
};

Lock::Lock() : impl_(std::make_unique<Impl>()) {}
Lock::~Lock() = default;

namespace {

// Collects the messages of the current HDF5 error stack, innermost first, and clears it.
std::string ErrorStackText() {
  std::vector<std::string> messages;
  auto walker = [](unsigned, const H5E_error2_t* err, void* data) -> herr_t {
    auto* out = static_cast<std::vector<std::string>*>(data);
    std::string text = err->desc != nullptr ? err->desc : "";
    char minor[256] = {0};
    if (H5Eget_msg(err->min_num, nullptr, minor, sizeof(minor)) > 0 && minor[0] != '\0') {
      text += text.empty() ? minor : std::string(" (") + minor + ")";
    }
    if (!text.empty() && std::find(out->begin(), out->end(), text) == out->end()) {
      out->push_back(text);
    }
    return 0;
  };
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, walker, &messages);
  H5Eclear2(H5E_DEFAULT);
  std::string joined;
  for (size_t i = 0; i < messages.size() && i < 4; ++i) {
    if (i) joined += "; ";
    joined += messages[i];
  }
  return joined.empty() ? "unknown HDF5 error" : joined;
}

// "<where>: <what> failed: <stack>".
Status H5Failure(StatusCode code, const std::string& where, const std::string& what) {
  return Status(code, where + ": " + what + " failed: " + ErrorStackText());
}

std::string JoinPath(const std::string& base, const std::string& child) {
  if (child.empty()) return base;
  if (base.empty() || base == "/") return "/" + child;
  return base + "/" + child;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Handles.

// Owns one hid_t and closes it with the matching H5*close function.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  ~Handle() { Reset(); }
  Handle(Handle&& other) noexcept : id_(other.id_), closer_(other.closer_) { other.id_ = -1; }
  Handle& operator=(Handle&& other) noexcept {
    if (this != &other) {
      Reset();
      id_ = other.id_;
      closer_ = other.closer_;
      other.id_ = -1;
    }
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;

  hid_t id() const { return id_; }
  bool valid() const { return id_ >= 0; }
  void Reset() {
    if (id_ >= 0 && closer_ != nullptr) {
      ErrorSilencer silencer;
      closer_(id_);
      H5Eclear2(H5E_DEFAULT);
    }
    id_ = -1;
  }
  // Closes now and reports failure (false).
  bool Close() {
    if (id_ < 0) return true;
    const herr_t rc = closer_(id_);
    id_ = -1;
    return rc >= 0;
  }

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

namespace {

Handle TypeHandle(hid_t id) { return Handle(id, &H5Tclose); }
Handle SpaceHandle(hid_t id) { return Handle(id, &H5Sclose); }
Handle PlistHandle(hid_t id) { return Handle(id, &H5Pclose); }
Handle DatasetHandle(hid_t id) { return Handle(id, &H5Dclose); }
Handle AttributeHandle(hid_t id) { return Handle(id, &H5Aclose); }

#define MPR_H5_GUARD() ::mpr::map::h5::Lock _mpr_h5_lock

// Memory and file types per C++ element type.
template <typename T>
struct TypeTraits;
#define MPR_H5_TYPE_TRAITS(T, memory_type, file_type, dtype) \
  template <>                                                \
  struct TypeTraits<T> {                                     \
    static hid_t Memory() { return memory_type; }            \
    static hid_t File() { return file_type; }                \
    static constexpr DType kDType = dtype;                   \
  }
MPR_H5_TYPE_TRAITS(double, H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, DType::kFloat64);
MPR_H5_TYPE_TRAITS(float, H5T_NATIVE_FLOAT, H5T_IEEE_F32LE, DType::kFloat32);
MPR_H5_TYPE_TRAITS(int64_t, H5T_NATIVE_INT64, H5T_STD_I64LE, DType::kInt64);
MPR_H5_TYPE_TRAITS(int32_t, H5T_NATIVE_INT32, H5T_STD_I32LE, DType::kInt32);
MPR_H5_TYPE_TRAITS(uint32_t, H5T_NATIVE_UINT32, H5T_STD_U32LE, DType::kUint32);
MPR_H5_TYPE_TRAITS(uint8_t, H5T_NATIVE_UINT8, H5T_STD_U8LE, DType::kUint8);
#undef MPR_H5_TYPE_TRAITS

DType ClassifyType(hid_t type) {
  const H5T_class_t cls = H5Tget_class(type);
  const size_t size = H5Tget_size(type);
  if (cls == H5T_FLOAT) {
    if (size == 8) return DType::kFloat64;
    if (size == 4) return DType::kFloat32;
  } else if (cls == H5T_INTEGER) {
    const bool is_signed = H5Tget_sign(type) == H5T_SGN_2;
    if (is_signed && size == 8) return DType::kInt64;
    if (is_signed && size == 4) return DType::kInt32;
    if (!is_signed && size == 4) return DType::kUint32;
    if (!is_signed && size == 1) return DType::kUint8;
  } else if (cls == H5T_STRING) {
    return DType::kString;
  }
  return DType::kOther;
}

// Strings are written fixed-length (UTF-8, NUL-padded, width = longest string, at least 1):
// they then live inline in the attribute or in checksummed dataset chunks. Variable-length
// strings would live in HDF5's global heap, which has no checksum and whose corruption makes
// HDF5 1.10 read out of bounds (seen when fuzzing map files).
Result<Handle> FixedStringType(size_t width) {
  Handle type = TypeHandle(H5Tcopy(H5T_C_S1));
  if (!type.valid() || H5Tset_size(type.id(), std::max<size_t>(1, width)) < 0 ||
      H5Tset_strpad(type.id(), H5T_STR_NULLPAD) < 0 || H5Tset_cset(type.id(), H5T_CSET_UTF8) < 0) {
    return H5Failure(StatusCode::kInternal, "HDF5", "creating a string type");
  }
  return type;
}

// Row-chunked, shuffle + deflate + Fletcher32 creation properties for an array of `dims` with
// `element_bytes` per element; every dimension extendible (so zero extents are legal).
Status SetCompressedLayout(const std::vector<hsize_t>& dims, uint64_t element_bytes,
                           const ArrayOptions& options, hid_t dcpl,
                           std::vector<hsize_t>* max_dims) {
  max_dims->assign(dims.size(), H5S_UNLIMITED);
  std::vector<hsize_t> chunk(dims.size());
  uint64_t row_elems = 1;
  for (size_t i = 1; i < dims.size(); ++i) {
    chunk[i] = std::max<hsize_t>(1, dims[i]);
    row_elems *= chunk[i];
  }
  const uint64_t row_bytes = row_elems * element_bytes;
  const uint64_t rows = std::max<uint64_t>(1, options.target_chunk_bytes / row_bytes);
  chunk[0] = static_cast<hsize_t>(std::max<uint64_t>(1, std::min<uint64_t>(rows, dims[0])));
  if (H5Pset_chunk(dcpl, static_cast<int>(chunk.size()), chunk.data()) < 0 ||
      H5Pset_shuffle(dcpl) < 0 ||
      H5Pset_deflate(dcpl, static_cast<unsigned>(options.deflate_level)) < 0 ||
      H5Pset_fletcher32(dcpl) < 0) {
    return H5Failure(StatusCode::kInternal, "HDF5", "setting chunking and filters");
  }
  return Status::Ok();
}

// Dataset access properties of a RowWriter's dataset: a chunk cache of one chunk. The rows are
// written in order, so only the chunk a block of rows ends in is ever revisited (by the next
// block); HDF5's default 1 MiB per open dataset would hold several finished chunks of each of
// a streamed map's many datasets for nothing.
Handle OneChunkCacheAccess(hid_t dcpl, uint64_t element_bytes) {
  Handle dapl = PlistHandle(H5Pcreate(H5P_DATASET_ACCESS));
  if (H5Pget_layout(dcpl) != H5D_CHUNKED) return dapl;
  std::vector<hsize_t> chunk(H5S_MAX_RANK, 1);
  const int rank = H5Pget_chunk(dcpl, H5S_MAX_RANK, chunk.data());
  if (rank > 0) {
    uint64_t bytes = element_bytes;
    for (int i = 0; i < rank; ++i) bytes *= chunk[static_cast<size_t>(i)];
    H5Pset_chunk_cache(dapl.id(), 11, static_cast<size_t>(bytes), 1.0);
  }
  return dapl;
}

Status CheckNoNul(const std::string& value, const std::string& where) {
  if (value.find('\0') != std::string::npos) {
    return Status::InvalidArgument(where + ": string contains a NUL character");
  }
  return Status::Ok();
}

// The product of dims[from..] into *product, false when it exceeds `limit` (checked factor by
// factor, so a shape whose product wraps around 2^64 cannot pass for a small one).
bool BoundedProduct(const std::vector<uint64_t>& dims, size_t from, uint64_t limit,
                    uint64_t* product) {
  uint64_t p = 1;
  for (size_t i = from; i < dims.size(); ++i) {
    if (dims[i] != 0 && p > limit / dims[i]) return false;
    p *= dims[i];
  }
  *product = p;
  return true;
}

std::vector<uint64_t> SpaceDims(hid_t space) {
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<uint64_t> dims;
  if (rank <= 0) return dims;
  std::vector<hsize_t> h(static_cast<size_t>(rank));
  H5Sget_simple_extent_dims(space, h.data(), nullptr);
  dims.assign(h.begin(), h.end());
  return dims;
}

// Reads the strings held by a string-typed object of `count` elements. `read` performs the
// H5Dread/H5Aread into the given memory type and buffer.
template <typename ReadFn>
Result<std::vector<std::string>> ReadStringElements(hid_t file_type, hid_t space, size_t count,
                                                    const std::string& where, ReadFn read) {
  std::vector<std::string> out;
  out.reserve(count);
  if (count == 0) return out;
  const H5T_cset_t cset = H5Tget_cset(file_type);
  if (H5Tis_variable_str(file_type) > 0) {
    Handle mem = TypeHandle(H5Tcopy(H5T_C_S1));
    H5Tset_size(mem.id(), H5T_VARIABLE);
    H5Tset_cset(mem.id(), cset);
    std::vector<char*> ptrs(count, nullptr);
    if (read(mem.id(), ptrs.data()) < 0) {
      return H5Failure(StatusCode::kCorrupt, where, "reading strings");
    }
    for (char* p : ptrs) out.emplace_back(p != nullptr ? p : "");
    H5Dvlen_reclaim(mem.id(), space, H5P_DEFAULT, ptrs.data());
  } else {
    const size_t size = H5Tget_size(file_type);
    Handle mem = TypeHandle(H5Tcopy(H5T_C_S1));
    H5Tset_size(mem.id(), size);
    H5Tset_cset(mem.id(), cset);
    H5Tset_strpad(mem.id(), H5T_STR_NULLPAD);
    std::vector<char> buffer(size * count, '\0');
    if (read(mem.id(), buffer.data()) < 0) {
      return H5Failure(StatusCode::kCorrupt, where, "reading strings");
    }
    const H5T_str_t pad = H5Tget_strpad(file_type);
    for (size_t i = 0; i < count; ++i) {
      const char* begin = buffer.data() + i * size;
      size_t len = strnlen(begin, size);
      if (pad == H5T_STR_SPACEPAD) {
        while (len > 0 && begin[len - 1] == ' ') --len;
      }
      out.emplace_back(begin, len);
    }
  }
  return out;
}

constexpr EnumName<DType> kDTypeNames[] = {
    {DType::kFloat64, "float64"}, {DType::kFloat32, "float32"}, {DType::kInt64, "int64"},
    {DType::kInt32, "int32"},     {DType::kUint32, "uint32"},   {DType::kUint8, "uint8"},
    {DType::kString, "string"}};

}  // namespace

const char* DTypeName(DType type) { return NameOf(kDTypeNames, type, "unsupported type"); }

uint64_t DatasetInfo::num_elements() const {
  uint64_t n = 1;
  for (uint64_t d : dims) n *= d;
  return n;
}

// ---------------------------------------------------------------------------------------------
// Group.

Group::Group() = default;
Group::Group(std::shared_ptr<Handle> handle, std::string file, std::string path,
             bool verify_checksums)
    : handle_(std::move(handle)),
      file_(std::move(file)),
      path_(std::move(path)),
      verify_checksums_(verify_checksums) {}
Group::~Group() = default;
Group::Group(Group&&) noexcept = default;
Group& Group::operator=(Group&&) noexcept = default;

std::string Group::Where(const std::string& child) const {
  return file_ + ": " + JoinPath(path_, child);
}

namespace {

// Type of the object at `name` below `loc` (H5I_GROUP, H5I_DATASET), H5I_BADID if the path
// does not resolve. Checks each component so that a missing intermediate group is not an error.
H5I_type_t ObjectType(hid_t loc, const std::string& name) {
  if (name.empty()) return H5I_BADID;
  size_t pos = 0;
  while (true) {
    const size_t slash = name.find('/', pos);
    const std::string prefix = name.substr(0, slash);
    if (prefix.empty() || H5Lexists(loc, prefix.c_str(), H5P_DEFAULT) <= 0) return H5I_BADID;
    if (slash == std::string::npos) break;
    pos = slash + 1;
  }
  const hid_t obj = H5Oopen(loc, name.c_str(), H5P_DEFAULT);
  if (obj < 0) {
    H5Eclear2(H5E_DEFAULT);
    return H5I_BADID;
  }
  const H5I_type_t type = H5Iget_type(obj);
  H5Oclose(obj);
  return type;
}

}  // namespace

bool Group::Has(const std::string& name) const {
  MPR_H5_GUARD();
  return ObjectType(handle_->id(), name) != H5I_BADID;
}

bool Group::HasGroup(const std::string& name) const {
  MPR_H5_GUARD();
  return ObjectType(handle_->id(), name) == H5I_GROUP;
}

bool Group::HasDataset(const std::string& name) const {
  MPR_H5_GUARD();
  return ObjectType(handle_->id(), name) == H5I_DATASET;
}

bool Group::HasAttribute(const std::string& name) const {
  MPR_H5_GUARD();
  const htri_t rc = H5Aexists(handle_->id(), name.c_str());
  H5Eclear2(H5E_DEFAULT);
  return rc > 0;
}

Result<Group> Group::OpenGroup(const std::string& name) const {
  MPR_H5_GUARD();
  const H5I_type_t type = ObjectType(handle_->id(), name);
  if (type == H5I_BADID) return Status::Corrupt(Where(name) + ": required group is missing");
  if (type != H5I_GROUP) return Status::Corrupt(Where(name) + ": is not a group");
  const hid_t id = H5Gopen2(handle_->id(), name.c_str(), H5P_DEFAULT);
  if (id < 0) return H5Failure(StatusCode::kCorrupt, Where(name), "opening group");
  return Group(std::make_shared<Handle>(id, &H5Gclose), file_, JoinPath(path_, name),
               verify_checksums_);
}

Result<Group> Group::CreateGroup(const std::string& name) {
  MPR_H5_GUARD();
  Handle lcpl = PlistHandle(H5Pcreate(H5P_LINK_CREATE));
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  const hid_t id = H5Gcreate2(handle_->id(), name.c_str(), lcpl.id(), H5P_DEFAULT, H5P_DEFAULT);
  if (id < 0) return H5Failure(StatusCode::kIoError, Where(name), "creating group");
  return Group(std::make_shared<Handle>(id, &H5Gclose), file_, JoinPath(path_, name),
               verify_checksums_);
}

namespace {

// Callback of H5Literate (Info = H5L_info_t) and H5Aiterate2 (H5A_info_t): appends each name to
// the std::vector<std::string> at `names`.
template <typename Info>
herr_t AppendName(hid_t, const char* name, const Info*, void* names) {
  static_cast<std::vector<std::string>*>(names)->emplace_back(name);
  return 0;
}

// The names `iterate` (H5Literate: links, H5Aiterate2: attributes) visits at `id`, in name
// order; a failure is kCorrupt naming `where` and `what` was being listed.
template <typename Info, typename Iterate>
Result<std::vector<std::string>> IteratedNames(Iterate iterate, hid_t id, const std::string& where,
                                               const char* what) {
  std::vector<std::string> names;
  if (iterate(id, H5_INDEX_NAME, H5_ITER_INC, nullptr, &AppendName<Info>, &names) < 0) {
    return H5Failure(StatusCode::kCorrupt, where, what);
  }
  return names;
}

}  // namespace

Result<std::vector<std::string>> Group::ChildNames() const {
  MPR_H5_GUARD();
  return IteratedNames<H5L_info_t>(&H5Literate, handle_->id(), Where(), "listing group members");
}

Result<std::vector<std::string>> Group::AttributeNames() const {
  MPR_H5_GUARD();
  return IteratedNames<H5A_info_t>(&H5Aiterate2, handle_->id(), Where(), "listing attributes");
}

Status Group::Move(const std::string& from, const std::string& to) {
  MPR_H5_GUARD();
  Handle lcpl = PlistHandle(H5Pcreate(H5P_LINK_CREATE));
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  if (H5Lmove(handle_->id(), from.c_str(), handle_->id(), to.c_str(), lcpl.id(), H5P_DEFAULT) < 0) {
    return H5Failure(StatusCode::kIoError, Where(from), "renaming to " + JoinPath(path_, to));
  }
  return Status::Ok();
}

Status Group::Remove(const std::string& name) {
  MPR_H5_GUARD();
  if (H5Ldelete(handle_->id(), name.c_str(), H5P_DEFAULT) < 0) {
    return H5Failure(StatusCode::kIoError, Where(name), "removing");
  }
  return Status::Ok();
}

// --- Attributes ---------------------------------------------------------------------------

namespace {

Status WriteScalarAttribute(hid_t loc, const std::string& where, const std::string& name,
                            hid_t file_type, hid_t mem_type, const void* value) {
  if (H5Aexists(loc, name.c_str()) > 0 && H5Adelete(loc, name.c_str()) < 0) {
    return H5Failure(StatusCode::kIoError, where, "replacing attribute " + name);
  }
  H5Eclear2(H5E_DEFAULT);
  Handle space = SpaceHandle(H5Screate(H5S_SCALAR));
  Handle attr = AttributeHandle(
      H5Acreate2(loc, name.c_str(), file_type, space.id(), H5P_DEFAULT, H5P_DEFAULT));
  if (!attr.valid() || H5Awrite(attr.id(), mem_type, value) < 0) {
    return H5Failure(StatusCode::kIoError, where, "writing attribute " + name);
  }
  return Status::Ok();
}

// A scalar attribute of a numeric type, stored with TypeTraits<T>'s little-endian file type.
template <typename T>
Status WriteNumericAttribute(hid_t loc, const std::string& where, const std::string& name,
                             T value) {
  return WriteScalarAttribute(loc, where, name, TypeTraits<T>::File(), TypeTraits<T>::Memory(),
                              &value);
}

}  // namespace

Status Group::WriteAttribute(const std::string& name, int32_t value) {
  MPR_H5_GUARD();
  return WriteNumericAttribute(handle_->id(), Where(), name, value);
}

Status Group::WriteAttribute(const std::string& name, int64_t value) {
  MPR_H5_GUARD();
  return WriteNumericAttribute(handle_->id(), Where(), name, value);
}

Status Group::WriteAttribute(const std::string& name, double value) {
  MPR_H5_GUARD();
  return WriteNumericAttribute(handle_->id(), Where(), name, value);
}

Status Group::WriteAttribute(const std::string& name, const std::string& value) {
  MPR_H5_GUARD();
  MPR_RETURN_IF_ERROR(CheckNoNul(value, Where() + " attribute " + name));
  MPR_ASSIGN_OR_RETURN(Handle type, FixedStringType(value.size()));
  std::string padded = value;
  padded.resize(std::max<size_t>(1, value.size()), '\0');
  return WriteScalarAttribute(handle_->id(), Where(), name, type.id(), type.id(), padded.data());
}

Result<DatasetInfo> Group::AttributeInfo(const std::string& name) const {
  MPR_H5_GUARD();
  if (H5Aexists(handle_->id(), name.c_str()) <= 0) {
    H5Eclear2(H5E_DEFAULT);
    return Status::Corrupt(Where() + ": required attribute '" + name + "' is missing");
  }
  Handle attr = AttributeHandle(H5Aopen(handle_->id(), name.c_str(), H5P_DEFAULT));
  if (!attr.valid()) return H5Failure(StatusCode::kCorrupt, Where(), "opening attribute " + name);
  Handle type = TypeHandle(H5Aget_type(attr.id()));
  Handle space = SpaceHandle(H5Aget_space(attr.id()));
  DatasetInfo info;
  info.dtype = ClassifyType(type.id());
  info.dims = SpaceDims(space.id());
  return info;
}

namespace {

// Opens a scalar attribute, checks it is scalar (or a 1-element 1-D array) and of the given
// class. Returns the attribute handle; `type` receives its file type.
Result<Handle> OpenScalarAttribute(hid_t loc, const std::string& where, const std::string& name,
                                   H5T_class_t want_class, const char* want_name, Handle* type) {
  if (H5Aexists(loc, name.c_str()) <= 0) {
    H5Eclear2(H5E_DEFAULT);
    return Status::Corrupt(where + ": required attribute '" + name + "' is missing");
  }
  Handle attr = AttributeHandle(H5Aopen(loc, name.c_str(), H5P_DEFAULT));
  if (!attr.valid()) return H5Failure(StatusCode::kCorrupt, where, "opening attribute " + name);
  *type = TypeHandle(H5Aget_type(attr.id()));
  Handle space = SpaceHandle(H5Aget_space(attr.id()));
  const hssize_t n = H5Sget_simple_extent_npoints(space.id());
  if (H5Tget_class(type->id()) != want_class) {
    return Status::Corrupt(where + ": attribute '" + name + "' has type " +
                           DTypeName(ClassifyType(type->id())) + ", expected " + want_name);
  }
  if (n != 1) {
    return Status::Corrupt(where + ": attribute '" + name + "' has " + std::to_string(n) +
                           " elements, expected a scalar");
  }
  return attr;
}

// The value of an attribute opened by OpenScalarAttribute, converted by HDF5 to `mem_type`.
template <typename T>
Result<T> ReadAttributeValue(const Handle& attr, hid_t mem_type, const std::string& where,
                             const std::string& name) {
  T v{};
  if (H5Aread(attr.id(), mem_type, &v) < 0) {
    return H5Failure(StatusCode::kCorrupt, where, "reading attribute " + name);
  }
  return v;
}

}  // namespace

Result<int64_t> Group::ReadInt64Attribute(const std::string& name) const {
  MPR_H5_GUARD();
  Handle type;
  MPR_ASSIGN_OR_RETURN(Handle attr, OpenScalarAttribute(handle_->id(), Where(), name, H5T_INTEGER,
                                                        "an integer", &type));
  if (H5Tget_sign(type.id()) == H5T_SGN_NONE && H5Tget_size(type.id()) >= 8) {
    MPR_ASSIGN_OR_RETURN(uint64_t v,
                         ReadAttributeValue<uint64_t>(attr, H5T_NATIVE_UINT64, Where(), name));
    if (v > static_cast<uint64_t>(INT64_MAX)) {
      return Status::Corrupt(Where() + ": attribute '" + name + "' = " + std::to_string(v) +
                             " does not fit int64");
    }
    return static_cast<int64_t>(v);
  }
  return ReadAttributeValue<int64_t>(attr, H5T_NATIVE_INT64, Where(), name);
}

Result<int32_t> Group::ReadInt32Attribute(const std::string& name) const {
  MPR_ASSIGN_OR_RETURN(int64_t v, ReadInt64Attribute(name));
  if (v < INT32_MIN || v > INT32_MAX) {
    return Status::Corrupt(Where() + ": attribute '" + name + "' = " + std::to_string(v) +
                           " does not fit int32");
  }
  return static_cast<int32_t>(v);
}

Result<double> Group::ReadDoubleAttribute(const std::string& name) const {
  MPR_H5_GUARD();
  Handle type;
  MPR_ASSIGN_OR_RETURN(
      Handle attr, OpenScalarAttribute(handle_->id(), Where(), name, H5T_FLOAT, "a float", &type));
  return ReadAttributeValue<double>(attr, H5T_NATIVE_DOUBLE, Where(), name);
}

Result<std::string> Group::ReadStringAttribute(const std::string& name) const {
  MPR_H5_GUARD();
  Handle type;
  MPR_ASSIGN_OR_RETURN(Handle attr, OpenScalarAttribute(handle_->id(), Where(), name, H5T_STRING,
                                                        "a string", &type));
  Handle space = SpaceHandle(H5Aget_space(attr.id()));
  const hid_t attr_id = attr.id();
  MPR_ASSIGN_OR_RETURN(
      std::vector<std::string> values,
      ReadStringElements(type.id(), space.id(), 1, Where() + " attribute " + name,
                         [attr_id](hid_t mem, void* buf) { return H5Aread(attr_id, mem, buf); }));
  return values.front();
}

// --- Datasets -----------------------------------------------------------------------------

template <typename T>
Status Group::WriteArrayImpl(const std::string& name, const std::vector<uint64_t>& dims,
                             const T* data, const ArrayOptions& options) {
  MPR_H5_GUARD();
  if (dims.empty()) return Status::Internal(Where(name) + ": WriteArray needs rank >= 1");
  if (options.deflate_level < 0 || options.deflate_level > 9 || options.target_chunk_bytes == 0) {
    return Status::Internal(Where(name) + ": bad ArrayOptions");
  }
  const std::vector<hsize_t> h(dims.begin(), dims.end());
  uint64_t count = 1;
  for (uint64_t d : dims) count *= d;
  Handle dcpl = PlistHandle(H5Pcreate(H5P_DATASET_CREATE));
  Handle space;
  if (options.compressed) {
    std::vector<hsize_t> max_dims;
    MPR_RETURN_IF_ERROR(
        SetCompressedLayout(h, sizeof(T), options, dcpl.id(), &max_dims).WithContext(Where(name)));
    space = SpaceHandle(H5Screate_simple(static_cast<int>(h.size()), h.data(), max_dims.data()));
  } else {
    space = SpaceHandle(H5Screate_simple(static_cast<int>(h.size()), h.data(), nullptr));
  }
  Handle dset = DatasetHandle(H5Dcreate2(handle_->id(), name.c_str(), TypeTraits<T>::File(),
                                         space.id(), H5P_DEFAULT, dcpl.id(), H5P_DEFAULT));
  if (!dset.valid()) return H5Failure(StatusCode::kIoError, Where(name), "creating dataset");
  if (count > 0 &&
      H5Dwrite(dset.id(), TypeTraits<T>::Memory(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
    return H5Failure(StatusCode::kIoError, Where(name), "writing dataset");
  }
  if (!dset.Close()) return H5Failure(StatusCode::kIoError, Where(name), "closing dataset");
  return Status::Ok();
}

// The public overloads, one per element type of TypeTraits, all WriteArrayImpl<T>.
#define MPR_H5_WRITE_ARRAY(T)                                                          \
  Status Group::WriteArray(const std::string& name, const std::vector<uint64_t>& dims, \
                           const T* data, const ArrayOptions& options) {               \
    return WriteArrayImpl(name, dims, data, options);                                  \
  }
MPR_H5_WRITE_ARRAY(double)
MPR_H5_WRITE_ARRAY(float)
MPR_H5_WRITE_ARRAY(int64_t)
MPR_H5_WRITE_ARRAY(int32_t)
MPR_H5_WRITE_ARRAY(uint32_t)
MPR_H5_WRITE_ARRAY(uint8_t)
#undef MPR_H5_WRITE_ARRAY

Status Group::WriteStrings(const std::string& name, const std::vector<std::string>& values) {
  MPR_H5_GUARD();
  size_t width = 1;
  for (size_t i = 0; i < values.size(); ++i) {
    MPR_RETURN_IF_ERROR(CheckNoNul(values[i], Where(name) + " row " + std::to_string(i)));
    width = std::max(width, values[i].size());
  }
  MPR_ASSIGN_OR_RETURN(Handle type, FixedStringType(width));
  const std::vector<hsize_t> dims = {values.size()};
  std::vector<hsize_t> max_dims;
  Handle dcpl = PlistHandle(H5Pcreate(H5P_DATASET_CREATE));
  MPR_RETURN_IF_ERROR(SetCompressedLayout(dims, width, ArrayOptions{}, dcpl.id(), &max_dims)
                          .WithContext(Where(name)));
  Handle space = SpaceHandle(H5Screate_simple(1, dims.data(), max_dims.data()));
  Handle dset = DatasetHandle(H5Dcreate2(handle_->id(), name.c_str(), type.id(), space.id(),
                                         H5P_DEFAULT, dcpl.id(), H5P_DEFAULT));
  if (!dset.valid()) return H5Failure(StatusCode::kIoError, Where(name), "creating dataset");
  if (!values.empty()) {
    std::vector<char> buffer(width * values.size(), '\0');
    for (size_t i = 0; i < values.size(); ++i) {
      std::copy(values[i].begin(), values[i].end(), buffer.begin() + i * width);
    }
    if (H5Dwrite(dset.id(), type.id(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()) < 0) {
      return H5Failure(StatusCode::kIoError, Where(name), "writing dataset");
    }
  }
  if (!dset.Close()) return H5Failure(StatusCode::kIoError, Where(name), "closing dataset");
  return Status::Ok();
}

// --- Row-by-row dataset writing -------------------------------------------------------------

namespace {

hid_t FileTypeOf(DType dtype) {
  switch (dtype) {
    case DType::kFloat64:
      return TypeTraits<double>::File();
    case DType::kFloat32:
      return TypeTraits<float>::File();
    case DType::kInt64:
      return TypeTraits<int64_t>::File();
    case DType::kInt32:
      return TypeTraits<int32_t>::File();
    case DType::kUint32:
      return TypeTraits<uint32_t>::File();
    case DType::kUint8:
      return TypeTraits<uint8_t>::File();
    default:
      break;
  }
  return -1;
}

// File and memory dataspaces selecting rows [first_row, first_row + count) of `dims`.
Status SelectRowBlock(hid_t dataset, const std::vector<uint64_t>& dims, uint64_t first_row,
                      uint64_t count, const std::string& where, Handle* file_space,
                      Handle* memory_space) {
  if (dims.empty() || first_row > dims[0] || count > dims[0] - first_row) {
    return Status::Internal(where + ": rows " + std::to_string(first_row) + " + " +
                            std::to_string(count) + " are outside the dataset's " +
                            std::to_string(dims.empty() ? 0 : dims[0]) + " rows");
  }
  *file_space = SpaceHandle(H5Dget_space(dataset));
  std::vector<hsize_t> start(dims.size(), 0), block(dims.begin(), dims.end());
  start[0] = first_row;
  block[0] = count;
  if (!file_space->valid() || H5Sselect_hyperslab(file_space->id(), H5S_SELECT_SET, start.data(),
                                                  nullptr, block.data(), nullptr) < 0) {
    return H5Failure(StatusCode::kInternal, where, "selecting rows");
  }
  *memory_space =
      SpaceHandle(H5Screate_simple(static_cast<int>(block.size()), block.data(), nullptr));
  if (!memory_space->valid()) return H5Failure(StatusCode::kInternal, where, "memory dataspace");
  return Status::Ok();
}

}  // namespace

RowWriter::RowWriter() = default;
RowWriter::~RowWriter() {
  MPR_H5_GUARD();
  dataset_.reset();
}
RowWriter::RowWriter(RowWriter&&) noexcept = default;
RowWriter& RowWriter::operator=(RowWriter&&) noexcept = default;

template <typename T>
Status RowWriter::WriteImpl(uint64_t first_row, uint64_t count, const T* data) {
  MPR_H5_GUARD();
  if (!dataset_ || TypeTraits<T>::kDType != dtype_) {
    return Status::Internal(where_ + ": writing " + DTypeName(TypeTraits<T>::kDType) +
                            " rows into a " + DTypeName(dtype_) + " dataset");
  }
  if (count == 0) return Status::Ok();
  Handle file_space, memory_space;
  MPR_RETURN_IF_ERROR(
      SelectRowBlock(dataset_->id(), dims_, first_row, count, where_, &file_space, &memory_space));
  if (H5Dwrite(dataset_->id(), TypeTraits<T>::Memory(), memory_space.id(), file_space.id(),
               H5P_DEFAULT, data) < 0) {
    return H5Failure(StatusCode::kIoError, where_, "writing rows");
  }
  return Status::Ok();
}

#define MPR_H5_WRITE_ROWS(T)                                                   \
  Status RowWriter::Write(uint64_t first_row, uint64_t count, const T* data) { \
    return WriteImpl(first_row, count, data);                                  \
  }
MPR_H5_WRITE_ROWS(double)
MPR_H5_WRITE_ROWS(float)
MPR_H5_WRITE_ROWS(int64_t)
MPR_H5_WRITE_ROWS(int32_t)
MPR_H5_WRITE_ROWS(uint32_t)
MPR_H5_WRITE_ROWS(uint8_t)
#undef MPR_H5_WRITE_ROWS

Status RowWriter::WriteStrings(uint64_t first_row, const std::vector<std::string>& values) {
  MPR_H5_GUARD();
  if (!dataset_ || dtype_ != DType::kString) {
    return Status::Internal(where_ + ": writing strings into a non-string dataset");
  }
  if (values.empty()) return Status::Ok();
  const size_t width = string_width_;
  std::vector<char> buffer(width * values.size(), '\0');
  for (size_t i = 0; i < values.size(); ++i) {
    const std::string row = " row " + std::to_string(first_row + i);
    MPR_RETURN_IF_ERROR(CheckNoNul(values[i], where_ + row));
    if (values[i].size() > width) {
      return Status::InvalidArgument(
          where_ + row + ": string of " + std::to_string(values[i].size()) +
          " bytes is longer than the dataset's width " + std::to_string(width));
    }
    std::copy(values[i].begin(), values[i].end(), buffer.begin() + i * width);
  }
  Handle file_space, memory_space;
  MPR_RETURN_IF_ERROR(SelectRowBlock(dataset_->id(), dims_, first_row, values.size(), where_,
                                     &file_space, &memory_space));
  MPR_ASSIGN_OR_RETURN(Handle type, FixedStringType(width));
  if (H5Dwrite(dataset_->id(), type.id(), memory_space.id(), file_space.id(), H5P_DEFAULT,
               buffer.data()) < 0) {
    return H5Failure(StatusCode::kIoError, where_, "writing strings");
  }
  return Status::Ok();
}

Result<RowWriter> Group::CreateArray(const std::string& name, DType dtype,
                                     const std::vector<uint64_t>& dims,
                                     const ArrayOptions& options) {
  MPR_H5_GUARD();
  const hid_t file_type = FileTypeOf(dtype);
  if (file_type < 0) {
    return Status::Internal(Where(name) + ": CreateArray needs a numeric element type");
  }
  if (dims.empty()) return Status::Internal(Where(name) + ": CreateArray needs rank >= 1");
  if (options.deflate_level < 0 || options.deflate_level > 9 || options.target_chunk_bytes == 0) {
    return Status::Internal(Where(name) + ": bad ArrayOptions");
  }
  const std::vector<hsize_t> h(dims.begin(), dims.end());
  Handle dcpl = PlistHandle(H5Pcreate(H5P_DATASET_CREATE));
  Handle space;
  if (options.compressed) {
    std::vector<hsize_t> max_dims;
    MPR_RETURN_IF_ERROR(
        SetCompressedLayout(h, H5Tget_size(file_type), options, dcpl.id(), &max_dims)
            .WithContext(Where(name)));
    space = SpaceHandle(H5Screate_simple(static_cast<int>(h.size()), h.data(), max_dims.data()));
  } else {
    space = SpaceHandle(H5Screate_simple(static_cast<int>(h.size()), h.data(), nullptr));
  }
  Handle dapl = OneChunkCacheAccess(dcpl.id(), H5Tget_size(file_type));
  const hid_t id = H5Dcreate2(handle_->id(), name.c_str(), file_type, space.id(), H5P_DEFAULT,
                              dcpl.id(), dapl.id());
  if (id < 0) return H5Failure(StatusCode::kIoError, Where(name), "creating dataset");
  RowWriter w;
  w.dataset_ = std::make_shared<Handle>(id, &H5Dclose);
  w.dtype_ = dtype;
  w.dims_ = dims;
  w.where_ = Where(name);
  return w;
}

Result<RowWriter> Group::CreateStrings(const std::string& name, uint64_t count, size_t width) {
  MPR_H5_GUARD();
  width = std::max<size_t>(1, width);
  MPR_ASSIGN_OR_RETURN(Handle type, FixedStringType(width));
  const std::vector<hsize_t> dims = {count};
  std::vector<hsize_t> max_dims;
  Handle dcpl = PlistHandle(H5Pcreate(H5P_DATASET_CREATE));
  MPR_RETURN_IF_ERROR(SetCompressedLayout(dims, width, ArrayOptions{}, dcpl.id(), &max_dims)
                          .WithContext(Where(name)));
  Handle space = SpaceHandle(H5Screate_simple(1, dims.data(), max_dims.data()));
  Handle dapl = OneChunkCacheAccess(dcpl.id(), width);
  const hid_t id = H5Dcreate2(handle_->id(), name.c_str(), type.id(), space.id(), H5P_DEFAULT,
                              dcpl.id(), dapl.id());
  if (id < 0) return H5Failure(StatusCode::kIoError, Where(name), "creating dataset");
  RowWriter w;
  w.dataset_ = std::make_shared<Handle>(id, &H5Dclose);
  w.dtype_ = DType::kString;
  w.dims_ = {count};
  w.string_width_ = width;
  w.where_ = Where(name);
  return w;
}

namespace {

Result<Handle> OpenDataset(hid_t loc, const std::string& where, const std::string& name) {
  const H5I_type_t type = ObjectType(loc, name);
  if (type == H5I_BADID) return Status::Corrupt(where + ": required dataset is missing");
  if (type != H5I_DATASET) return Status::Corrupt(where + ": is not a dataset");
  Handle dset = DatasetHandle(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  if (!dset.valid()) return H5Failure(StatusCode::kCorrupt, where, "opening dataset");
  return dset;
}

// A dataset opened for reading as elements of `expected`, with its (simple) dataspace; Corrupt
// naming it when the stored type differs or the dataspace is not an array.
struct ReadableDataset {
  Handle dset;
  Handle space;
};

Result<ReadableDataset> OpenForReading(hid_t loc, const std::string& where, const std::string& name,
                                       DType expected) {
  MPR_ASSIGN_OR_RETURN(Handle dset, OpenDataset(loc, where, name));
  Handle type = TypeHandle(H5Dget_type(dset.id()));
  const DType stored = ClassifyType(type.id());
  if (stored != expected) {
    return Status::Corrupt(where + ": dataset has element type " + std::string(DTypeName(stored)) +
                           ", expected " + DTypeName(expected));
  }
  Handle space = SpaceHandle(H5Dget_space(dset.id()));
  if (H5Sget_simple_extent_type(space.id()) != H5S_SIMPLE) {
    return Status::Corrupt(where + ": dataset is not a simple (array) dataspace");
  }
  return ReadableDataset{std::move(dset), std::move(space)};
}

}  // namespace

Result<DatasetInfo> Group::DatasetInfoOf(const std::string& name) const {
  MPR_H5_GUARD();
  MPR_ASSIGN_OR_RETURN(Handle dset, OpenDataset(handle_->id(), Where(name), name));
  Handle type = TypeHandle(H5Dget_type(dset.id()));
  Handle space = SpaceHandle(H5Dget_space(dset.id()));
  Handle dcpl = PlistHandle(H5Dget_create_plist(dset.id()));
  DatasetInfo info;
  info.dtype = ClassifyType(type.id());
  info.dims = SpaceDims(space.id());
  if (H5Pget_layout(dcpl.id()) == H5D_CHUNKED) {
    info.chunked = true;
    std::vector<hsize_t> chunk(std::max<size_t>(1, info.dims.size()));
    const int rank = H5Pget_chunk(dcpl.id(), static_cast<int>(chunk.size()), chunk.data());
    if (rank > 0) info.chunk_dims.assign(chunk.begin(), chunk.begin() + rank);
  }
  const int nfilters = H5Pget_nfilters(dcpl.id());
  for (int i = 0; i < nfilters; ++i) {
    unsigned flags = 0;
    size_t nelmts = 0;
    unsigned filter_config = 0;
    const H5Z_filter_t f = H5Pget_filter2(dcpl.id(), static_cast<unsigned>(i), &flags, &nelmts,
                                          nullptr, 0, nullptr, &filter_config);
    if (f == H5Z_FILTER_DEFLATE) info.deflate = true;
    if (f == H5Z_FILTER_SHUFFLE) info.shuffle = true;
    if (f == H5Z_FILTER_FLETCHER32) info.fletcher32 = true;
  }
  return info;
}

template <typename T>
Status Group::ReadArrayImpl(const std::string& name, std::vector<T>* out,
                            std::vector<uint64_t>* dims) const {
  MPR_H5_GUARD();
  const std::string where = Where(name);
  MPR_ASSIGN_OR_RETURN(ReadableDataset opened,
                       OpenForReading(handle_->id(), where, name, TypeTraits<T>::kDType));
  const Handle& dset = opened.dset;
  const Handle& space = opened.space;
  std::vector<uint64_t> shape = SpaceDims(space.id());
  // Guard against absurd sizes from corrupt metadata before allocating.
  uint64_t count = 0;
  if (!BoundedProduct(shape, 0, (uint64_t{1} << 40) / sizeof(T), &count)) {
    return Status::Corrupt(where + ": dataset claims more than " +
                           std::to_string((uint64_t{1} << 40) / sizeof(T)) + " elements");
  }
  out->assign(static_cast<size_t>(count), T{});
  if (count > 0) {
    Handle dxpl = PlistHandle(H5Pcreate(H5P_DATASET_XFER));
    H5Pset_edc_check(dxpl.id(), verify_checksums_ ? H5Z_ENABLE_EDC : H5Z_DISABLE_EDC);
    if (H5Dread(dset.id(), TypeTraits<T>::Memory(), H5S_ALL, H5S_ALL, dxpl.id(), out->data()) < 0) {
      out->clear();
      return H5Failure(StatusCode::kCorrupt, where,
                       "reading dataset (checksum, decompression or I/O error)");
    }
  }
  if (dims != nullptr) *dims = std::move(shape);
  return Status::Ok();
}

// The public overloads, one per element type of TypeTraits, all ReadArrayImpl<T>.
#define MPR_H5_READ_ARRAY(T)                                            \
  Status Group::ReadArray(const std::string& name, std::vector<T>* out, \
                          std::vector<uint64_t>* dims) const {          \
    return ReadArrayImpl(name, out, dims);                              \
  }
MPR_H5_READ_ARRAY(double)
MPR_H5_READ_ARRAY(float)
MPR_H5_READ_ARRAY(int64_t)
MPR_H5_READ_ARRAY(int32_t)
MPR_H5_READ_ARRAY(uint32_t)
MPR_H5_READ_ARRAY(uint8_t)
#undef MPR_H5_READ_ARRAY

template <typename T>
Status Group::ReadRowsImpl(const std::string& name, uint64_t first_row, uint64_t count,
                           std::vector<T>* out, std::vector<uint64_t>* dims) const {
  MPR_H5_GUARD();
  const std::string where = Where(name);
  MPR_ASSIGN_OR_RETURN(ReadableDataset opened,
                       OpenForReading(handle_->id(), where, name, TypeTraits<T>::kDType));
  const Handle& dset = opened.dset;
  const Handle& space = opened.space;
  const std::vector<uint64_t> shape = SpaceDims(space.id());
  if (shape.empty() || first_row > shape[0] || count > shape[0] - first_row) {
    return Status::Corrupt(where + ": rows " + std::to_string(first_row) + " + " +
                           std::to_string(count) + " are outside its " +
                           std::to_string(shape.empty() ? 0 : shape[0]) + " rows");
  }
  uint64_t row_elems = 0;
  if (!BoundedProduct(shape, 1, (uint64_t{1} << 40) / sizeof(T), &row_elems) ||
      (count > 0 && row_elems > (uint64_t{1} << 40) / sizeof(T) / count)) {
    return Status::Corrupt(where + ": dataset claims more than " +
                           std::to_string((uint64_t{1} << 40) / sizeof(T)) + " elements in " +
                           std::to_string(count) + " rows");
  }
  out->assign(static_cast<size_t>(count * row_elems), T{});
  if (count > 0 && row_elems > 0) {
    Handle file_space, memory_space;
    MPR_RETURN_IF_ERROR(
        SelectRowBlock(dset.id(), shape, first_row, count, where, &file_space, &memory_space));
    Handle dxpl = PlistHandle(H5Pcreate(H5P_DATASET_XFER));
    H5Pset_edc_check(dxpl.id(), verify_checksums_ ? H5Z_ENABLE_EDC : H5Z_DISABLE_EDC);
    if (H5Dread(dset.id(), TypeTraits<T>::Memory(), memory_space.id(), file_space.id(), dxpl.id(),
                out->data()) < 0) {
      out->clear();
      return H5Failure(StatusCode::kCorrupt, where,
                       "reading rows (checksum, decompression or I/O error)");
    }
  }
  if (dims != nullptr) *dims = shape;
  return Status::Ok();
}

#define MPR_H5_READ_ROWS(T)                                                           \
  Status Group::ReadRows(const std::string& name, uint64_t first_row, uint64_t count, \
                         std::vector<T>* out, std::vector<uint64_t>* dims) const {    \
    return ReadRowsImpl(name, first_row, count, out, dims);                           \
  }
MPR_H5_READ_ROWS(float)
MPR_H5_READ_ROWS(uint8_t)
MPR_H5_READ_ROWS(uint32_t)
MPR_H5_READ_ROWS(int64_t)
MPR_H5_READ_ROWS(int32_t)
MPR_H5_READ_ROWS(double)
#undef MPR_H5_READ_ROWS

Result<std::vector<std::string>> Group::ReadStrings(const std::string& name) const {
  // The whole dataset as one block of rows: the first call checks it and counts its rows.
  uint64_t rows = 0;
  MPR_RETURN_IF_ERROR(ReadStringRows(name, 0, 0, &rows).status());
  return ReadStringRows(name, 0, rows, nullptr);
}

Result<std::vector<std::string>> Group::ReadStringRows(const std::string& name, uint64_t first_row,
                                                       uint64_t count, uint64_t* rows) const {
  MPR_H5_GUARD();
  const std::string where = Where(name);
  MPR_ASSIGN_OR_RETURN(Handle dset, OpenDataset(handle_->id(), where, name));
  Handle type = TypeHandle(H5Dget_type(dset.id()));
  if (H5Tget_class(type.id()) != H5T_STRING) {
    return Status::Corrupt(where + ": dataset has element type " +
                           std::string(DTypeName(ClassifyType(type.id()))) + ", expected string");
  }
  Handle space = SpaceHandle(H5Dget_space(dset.id()));
  const std::vector<uint64_t> shape = SpaceDims(space.id());
  if (shape.size() != 1) return Status::Corrupt(where + ": string dataset must be 1-D");
  if (first_row > shape[0] || count > shape[0] - first_row) {
    return Status::Corrupt(where + ": rows " + std::to_string(first_row) + " + " +
                           std::to_string(count) + " are outside its " + std::to_string(shape[0]) +
                           " rows");
  }
  if (count > (uint64_t{1} << 32)) {
    return Status::Corrupt(where + ": " + std::to_string(count) + " strings asked for");
  }
  if (rows != nullptr) *rows = shape[0];
  if (count == 0) return std::vector<std::string>();
  Handle file_space, memory_space;
  MPR_RETURN_IF_ERROR(
      SelectRowBlock(dset.id(), shape, first_row, count, where, &file_space, &memory_space));
  Handle dxpl = PlistHandle(H5Pcreate(H5P_DATASET_XFER));
  H5Pset_edc_check(dxpl.id(), verify_checksums_ ? H5Z_ENABLE_EDC : H5Z_DISABLE_EDC);
  const hid_t dset_id = dset.id(), dxpl_id = dxpl.id();
  const hid_t mem_space = memory_space.id(), disk_space = file_space.id();
  return ReadStringElements(type.id(), mem_space, static_cast<size_t>(count), where,
                            [=](hid_t mem, void* buf) {
                              return H5Dread(dset_id, mem, mem_space, disk_space, dxpl_id, buf);
                            });
}

// ---------------------------------------------------------------------------------------------
// File.

File::File() = default;
File::File(std::shared_ptr<Handle> handle, std::string path, bool verify_checksums)
    : handle_(std::move(handle)), path_(std::move(path)), verify_checksums_(verify_checksums) {}
File::~File() = default;
File::File(File&&) noexcept = default;
File& File::operator=(File&&) noexcept = default;

Group File::Root() const {
  MPR_H5_GUARD();
  return Group(std::make_shared<Handle>(H5Gopen2(handle_->id(), "/", H5P_DEFAULT), &H5Gclose),
               path_, "/", verify_checksums_);
}

namespace {

Status CheckReadable(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return Status::NotFound(path + ": no such file");
  if (!S_ISREG(st.st_mode)) return Status::IoError(path + ": not a regular file");
  const htri_t is_hdf5 = H5Fis_hdf5(path.c_str());
  if (is_hdf5 <= 0) {
    H5Eclear2(H5E_DEFAULT);
    return Status::Corrupt(path + ": not an HDF5 file (no HDF5 signature)");
  }
  return Status::Ok();
}

}  // namespace

Result<File> File::Open(const std::string& path, Mode mode, bool verify_checksums) {
  MPR_H5_GUARD();
  MPR_RETURN_IF_ERROR(CheckReadable(path));
  const hid_t id =
      H5Fopen(path.c_str(), mode == Mode::kReadOnly ? H5F_ACC_RDONLY : H5F_ACC_RDWR, H5P_DEFAULT);
  if (id < 0) {
    // HDF5 1.10 locks a file it opens; one held open for writing elsewhere (h5py "r+", a
    // tool still writing it) is refused with "unable to lock file". That is no damage: a caller
    // told "corrupt" might delete or re-fetch a good map.
    const std::string stack = ErrorStackText();
    if (stack.find("nable to lock file") != std::string::npos) {
      // EAGAIN / EWOULDBLOCK (errno 11): held by another process; anything else: the file
      // system takes no locks at all.
      if (stack.find("errno = 11,") != std::string::npos) {
        return Status::IoError(path +
                               ": the file is locked by another process that has it open for "
                               "writing; try again when it is closed (" +
                               stack + ")");
      }
      return Status::IoError(path +
                             ": the file system refused the lock HDF5 takes on the file (on a "
                             "file system without locks, set HDF5_USE_FILE_LOCKING=FALSE) (" +
                             stack + ")");
    }
    return Status::Corrupt(path + ": opening HDF5 file (truncated or damaged?) failed: " + stack);
  }
  return File(std::make_shared<Handle>(id, &H5Fclose), path, verify_checksums);
}

Result<File> File::OpenInMemoryCopy(const std::string& path, bool verify_checksums) {
  MPR_H5_GUARD();
  MPR_RETURN_IF_ERROR(CheckReadable(path));
  MPR_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  Handle fapl = PlistHandle(H5Pcreate(H5P_FILE_ACCESS));
  // Core driver without backing store: the image is copied into memory and never written back.
  if (H5Pset_fapl_core(fapl.id(), 1 << 20, 0) < 0 ||
      H5Pset_file_image(fapl.id(), bytes.data(), bytes.size()) < 0) {
    return H5Failure(StatusCode::kInternal, path, "setting up an in-memory file image");
  }
  // The core driver refuses to open an image under the name of an existing file, so the image
  // gets a name that does not exist; messages keep using `path`.
  const std::string image_name = path + ".in-memory-image-" + std::to_string(getpid());
  const hid_t id = H5Fopen(image_name.c_str(), H5F_ACC_RDWR, fapl.id());
  if (id < 0) {
    return H5Failure(StatusCode::kCorrupt, path, "opening HDF5 file image (truncated or damaged?)");
  }
  return File(std::make_shared<Handle>(id, &H5Fclose), path, verify_checksums);
}

Result<File> File::Create(const std::string& path) {
  MPR_H5_GUARD();
  // HDF5 1.10 file format: superblock, object headers, heaps and chunk indexes all carry
  // checksums (with the 1.8 format a damaged v1 B-tree chunk index silently reads as fill
  // values), and attributes may exceed 64 KiB. Every HDF5 >= 1.10 (h5py, h5dump) reads it.
  Handle fapl = PlistHandle(H5Pcreate(H5P_FILE_ACCESS));
  if (H5Pset_libver_bounds(fapl.id(), H5F_LIBVER_V110, H5F_LIBVER_V110) < 0) {
    return H5Failure(StatusCode::kInternal, path, "setting the file format version");
  }
  const hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.id());
  if (id < 0) return H5Failure(StatusCode::kIoError, path, "creating HDF5 file");
  return File(std::make_shared<Handle>(id, &H5Fclose), path, /*verify_checksums=*/true);
}

Status File::Close() {
  MPR_H5_GUARD();
  if (!handle_ || !handle_->valid()) return Status::Ok();
  const ssize_t open_objects = H5Fget_obj_count(handle_->id(), H5F_OBJ_ALL | H5F_OBJ_LOCAL);
  if (H5Fflush(handle_->id(), H5F_SCOPE_GLOBAL) < 0) {
    return H5Failure(StatusCode::kIoError, path_, "flushing HDF5 file");
  }
  if (open_objects > 1) {
    return Status::Internal(path_ + ": closing an HDF5 file with " +
                            std::to_string(open_objects - 1) + " objects still open");
  }
  if (handle_.use_count() > 1) {
    return Status::Internal(path_ + ": closing an HDF5 file that is still shared");
  }
  if (!handle_->Close()) return H5Failure(StatusCode::kIoError, path_, "closing HDF5 file");
  handle_.reset();
  return Status::Ok();
}

}  // namespace mpr::map::h5
