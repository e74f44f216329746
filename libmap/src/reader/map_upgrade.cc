// Version handling for map files and the registry of upgrade steps.
//
// Old layouts are never decoded by special-case code in the reader. Instead the file is loaded
// into an in-memory HDF5 image (h5::File::OpenInMemoryCopy; nothing reaches the disk) and each
// registered step rewrites it in place into the next layout, until it is the current one;
// the one v1 decoder then reads it. Adding v2 means: bump kSchemaVersionMajor, write the v2
// decoder, and register a v1 -> v2 step here.
//
// Layout v0 ("pre-release", schemas/route_map_v1.md, section "Version history"):
//   root attributes: format = "mpr-route-map", schema_version_major = 0,
//     schema_version_minor = 0, image_width, image_height (int32, px), utm_zone (int32:
//     +zone northern hemisphere, -zone southern, 0 = no fixes)
//   /frames/name      string [N]     frame ids
//   /frames/time_ms   float64 [N]    timestamps in milliseconds (NaN = unknown)
//   /frames/image     string [N]     colour image source
//   /frames/position  float64 [N, 2] (lat_deg, lon_deg); (0, 0) = no fix
//   /frames/utm       float64 [N, 2] (easting_m, northing_m) in the map's zone (ignored without
//                                    a fix)
//   /channels/<kind>/<modality>      as v1 but without the `index` and `rows` attributes
//                                    (channel order = name order)
//   no /segments, /vocabulary, /grid, /matcher, /provenance.
#include "map_upgrade.h"

#include <cmath>
#include <cstdlib>

#include "h5/map_format.h"
#include "mpr/map/core/grid_index.h"
#include "mpr/map/core/route_map.h"

namespace mpr::map::internal {
namespace {

std::string VersionText(int major, int minor) {
  return std::to_string(major) + "." + std::to_string(minor);
}

// v0.0 -> v1.0 (see the file comment for v0).
Status UpgradeV0ToV1(h5::Group& root, const std::string& path) {
  // Root attributes.
  MPR_ASSIGN_OR_RETURN(int32_t width, root.ReadInt32Attribute("image_width"));
  MPR_ASSIGN_OR_RETURN(int32_t height, root.ReadInt32Attribute("image_height"));
  MPR_ASSIGN_OR_RETURN(int32_t signed_zone, root.ReadInt32Attribute("utm_zone"));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("image_width_px", width));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("image_height_px", height));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("utm_zone", static_cast<int32_t>(std::abs(signed_zone))));
  MPR_RETURN_IF_ERROR(root.WriteAttribute("utm_hemisphere", signed_zone < 0 ? "south" : "north"));

  // Frames: rename, convert units, split the [N, 2] arrays, add the fields v0 lacked.
  MPR_ASSIGN_OR_RETURN(h5::Group frames, root.OpenGroup("frames"));
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> names, frames.ReadStrings("name"));
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> images, frames.ReadStrings("image"));
  const size_t n = names.size();
  std::vector<double> time_ms, position, utm;
  std::vector<uint64_t> dims;
  MPR_RETURN_IF_ERROR(frames.ReadArray("time_ms", &time_ms, &dims));
  if (dims != std::vector<uint64_t>{n})
    return Status::Corrupt(frames.Where("time_ms") + ": bad shape");
  MPR_RETURN_IF_ERROR(frames.ReadArray("position", &position, &dims));
  if (dims != std::vector<uint64_t>{n, 2}) {
    return Status::Corrupt(frames.Where("position") + ": expected shape [frames, 2]");
  }
  MPR_RETURN_IF_ERROR(frames.ReadArray("utm", &utm, &dims));
  if (dims != std::vector<uint64_t>{n, 2}) {
    return Status::Corrupt(frames.Where("utm") + ": expected shape [frames, 2]");
  }
  if (images.size() != n) return Status::Corrupt(frames.Where("image") + ": bad length");
  std::vector<double> timestamp(n), lat(n), lon(n), east(n), north(n), unknown(n, kNaN);
  std::vector<uint8_t> valid(n);
  std::vector<int32_t> segment(n, 0);
  for (size_t i = 0; i < n; ++i) {
    timestamp[i] = time_ms[i] / 1000.0;
    const bool fix = std::isfinite(position[2 * i]) && std::isfinite(position[2 * i + 1]) &&
                     !(position[2 * i] == 0.0 && position[2 * i + 1] == 0.0);
    lat[i] = fix ? position[2 * i] : kNaN;
    lon[i] = fix ? position[2 * i + 1] : kNaN;
    east[i] = fix ? utm[2 * i] : kNaN;
    north[i] = fix ? utm[2 * i + 1] : kNaN;
    valid[i] = fix ? 1 : 0;
  }
  for (const char* old : {"name", "image", "time_ms", "position", "utm"}) {
    MPR_RETURN_IF_ERROR(frames.Remove(old));
  }
  const std::vector<uint64_t> d1 = {static_cast<uint64_t>(n)};
  const std::vector<std::string> empty(n);
  MPR_RETURN_IF_ERROR(frames.WriteAttribute("count", static_cast<int64_t>(n)));
  MPR_RETURN_IF_ERROR(frames.WriteStrings("id", names));
  MPR_RETURN_IF_ERROR(frames.WriteStrings("color_source", images));
  MPR_RETURN_IF_ERROR(frames.WriteStrings("depth_source", empty));
  MPR_RETURN_IF_ERROR(frames.WriteStrings("infrared_source", empty));
  MPR_RETURN_IF_ERROR(frames.WriteArray("timestamp_s", d1, timestamp.data()));
  MPR_RETURN_IF_ERROR(frames.WriteArray("lat_deg", d1, lat.data()));
  MPR_RETURN_IF_ERROR(frames.WriteArray("lon_deg", d1, lon.data()));
  MPR_RETURN_IF_ERROR(frames.WriteArray("alt_m", d1, unknown.data()));
  MPR_RETURN_IF_ERROR(frames.WriteArray("accuracy_m", d1, unknown.data()));
  MPR_RETURN_IF_ERROR(frames.WriteArray("easting_m", d1, east.data()));
  MPR_RETURN_IF_ERROR(frames.WriteArray("northing_m", d1, north.data()));
  MPR_RETURN_IF_ERROR(frames.WriteArray("gnss_valid", d1, valid.data()));
  MPR_RETURN_IF_ERROR(frames.WriteArray("segment", d1, segment.data()));

  // One segment covering everything (v0 maps were single traversals).
  MPR_ASSIGN_OR_RETURN(h5::Group segments, root.CreateGroup("segments"));
  const int64_t nseg = n > 0 ? 1 : 0;
  const std::vector<uint64_t> ds = {static_cast<uint64_t>(nseg)};
  const int64_t first = 0;
  const int64_t count = static_cast<int64_t>(n);
  MPR_RETURN_IF_ERROR(segments.WriteAttribute("count", nseg));
  MPR_RETURN_IF_ERROR(segments.WriteStrings("name", std::vector<std::string>(nseg, "route")));
  MPR_RETURN_IF_ERROR(segments.WriteStrings("source", std::vector<std::string>(nseg, path)));
  MPR_RETURN_IF_ERROR(segments.WriteArray("first_frame", ds, &first));
  MPR_RETURN_IF_ERROR(segments.WriteArray("frame_count", ds, &count));

  // Channels: add `index` (name order) and `rows`; collect names for the default weights.
  nlohmann::json weights = nlohmann::json::object();
  MPR_ASSIGN_OR_RETURN(h5::Group channels, root.OpenGroup("channels"));
  MPR_ASSIGN_OR_RETURN(std::vector<std::string> kinds, channels.ChildNames());
  int32_t index = 0;
  for (const std::string& kind : kinds) {
    MPR_ASSIGN_OR_RETURN(h5::Group kind_group, channels.OpenGroup(kind));
    MPR_ASSIGN_OR_RETURN(std::vector<std::string> modalities, kind_group.ChildNames());
    for (const std::string& modality : modalities) {
      MPR_ASSIGN_OR_RETURN(h5::Group c, kind_group.OpenGroup(modality));
      MPR_ASSIGN_OR_RETURN(std::string name, c.ReadStringAttribute("name"));
      int64_t rows = 0;
      if (c.HasDataset("indptr")) {
        MPR_ASSIGN_OR_RETURN(h5::DatasetInfo info, c.DatasetInfoOf("indptr"));
        rows = info.dims.empty() || info.dims[0] == 0 ? 0 : static_cast<int64_t>(info.dims[0]) - 1;
      } else {
        MPR_ASSIGN_OR_RETURN(h5::DatasetInfo info, c.DatasetInfoOf("data"));
        rows = info.dims.empty() ? 0 : static_cast<int64_t>(info.dims[0]);
      }
      MPR_RETURN_IF_ERROR(c.WriteAttribute("index", index++));
      MPR_RETURN_IF_ERROR(c.WriteAttribute("rows", rows));
      weights[name] = 1.0;
    }
  }
  MPR_RETURN_IF_ERROR(channels.WriteAttribute("count", static_cast<int64_t>(index)));

  // Grid index over the fixes (default cell = default gating radius).
  MPR_ASSIGN_OR_RETURN(GridIndex grid,
                       GridIndex::Build(east, north, MatcherParams{}.gnss_radius_m));
  MPR_ASSIGN_OR_RETURN(h5::Group g, root.CreateGroup("grid"));
  MPR_RETURN_IF_ERROR(g.WriteAttribute("cell_size_m", grid.cell_size_m));
  MPR_RETURN_IF_ERROR(g.WriteArray("cell_x", {grid.cell_x.size()}, grid.cell_x.data()));
  MPR_RETURN_IF_ERROR(g.WriteArray("cell_y", {grid.cell_y.size()}, grid.cell_y.data()));
  MPR_RETURN_IF_ERROR(
      g.WriteArray("cell_offset", {grid.cell_offset.size()}, grid.cell_offset.data()));
  MPR_RETURN_IF_ERROR(
      g.WriteArray("frame_index", {grid.frame_index.size()}, grid.frame_index.data()));

  // Default matcher parameters, every channel weighted 1.
  const MatcherParams defaults;
  MPR_ASSIGN_OR_RETURN(h5::Group m, root.CreateGroup("matcher"));
  MPR_RETURN_IF_ERROR(m.WriteAttribute("weights", weights.dump()));
  MPR_RETURN_IF_ERROR(m.WriteAttribute("n_q", defaults.n_q));
  MPR_RETURN_IF_ERROR(m.WriteAttribute("v_min", defaults.v_min));
  MPR_RETURN_IF_ERROR(m.WriteAttribute("v_max", defaults.v_max));
  MPR_RETURN_IF_ERROR(m.WriteAttribute("threshold", defaults.threshold));
  MPR_RETURN_IF_ERROR(m.WriteAttribute("gnss_radius_m", defaults.gnss_radius_m));

  // Provenance: record the upgrade itself.
  MPR_ASSIGN_OR_RETURN(h5::Group prov, root.CreateGroup("provenance"));
  MPR_RETURN_IF_ERROR(prov.WriteAttribute("count", int64_t{1}));
  MPR_ASSIGN_OR_RETURN(h5::Group p0, prov.CreateGroup("0"));
  const nlohmann::json config = {{"upgraded_from", "0.0"}, {"upgraded_to", "1.0"}};
  MPR_RETURN_IF_ERROR(p0.WriteAttribute("tool", "map_upgrade"));
  MPR_RETURN_IF_ERROR(p0.WriteAttribute("tool_version", "v0-to-v1"));
  MPR_RETURN_IF_ERROR(p0.WriteAttribute("created_utc", ""));
  MPR_RETURN_IF_ERROR(p0.WriteAttribute("config", config.dump()));
  MPR_RETURN_IF_ERROR(p0.WriteStrings("input_role", {"map"}));
  MPR_RETURN_IF_ERROR(p0.WriteStrings("input_path", {path}));
  MPR_RETURN_IF_ERROR(p0.WriteStrings("input_sha256", {""}));
  MPR_RETURN_IF_ERROR(p0.WriteStrings("skipped_frames", {}));

  // The v0 root attributes image_width / image_height stay in the in-memory copy; the v1
  // decoder ignores attributes it does not know.
  return Status::Ok();
}

}  // namespace

const std::vector<UpgradeStep>& UpgradeSteps() {
  static const std::vector<UpgradeStep> steps = {
      {0, 0, 1, 0,
       "v0.0 -> v1.0: frames renamed and split, timestamps ms -> s, (0,0) no-fix "
       "-> NaN, one segment, grid index built, default matcher parameters",
       &UpgradeV0ToV1},
  };
  return steps;
}

Result<OpenedMap> OpenMapForReading(const std::string& path, const char* expected_format,
                                    bool verify_checksums) {
  h5::Lock lock;
  OpenedMap opened;
  MPR_ASSIGN_OR_RETURN(opened.file,
                       h5::File::Open(path, h5::File::Mode::kReadOnly, verify_checksums));
  {
    h5::Group root = opened.file.Root();
    if (!root.HasAttribute("format")) {
      return Status::Corrupt(path + ": not an mpr file (root attribute 'format' is missing)");
    }
    MPR_ASSIGN_OR_RETURN(std::string format_name, root.ReadStringAttribute("format"));
    if (format_name != expected_format) {
      return Status::Corrupt(path + ": root attribute 'format' is '" + format_name +
                             "', expected '" + expected_format + "'");
    }
    MPR_ASSIGN_OR_RETURN(opened.file_major, root.ReadInt32Attribute("schema_version_major"));
    MPR_ASSIGN_OR_RETURN(opened.file_minor, root.ReadInt32Attribute("schema_version_minor"));
  }
  const std::string file_version = VersionText(opened.file_major, opened.file_minor);
  const std::string our_version = VersionText(kSchemaVersionMajor, kSchemaVersionMinor);
  if (opened.file_major > kSchemaVersionMajor) {
    return Status::UnsupportedVersion(path + ": schema version " + file_version +
                                      " is newer than this build reads (" + our_version +
                                      "); use a newer mpr");
  }
  if (opened.file_major < 0 || opened.file_minor < 0) {
    return Status::Corrupt(path + ": invalid schema version " + file_version);
  }
  int major = opened.file_major;
  int minor = opened.file_minor;
  // The current major at any minor: minor versions only add objects, read as is.
  if (major == kSchemaVersionMajor) return opened;

  if (std::string(expected_format) != format::kMapFormat) {
    return Status::UnsupportedVersion(path + ": schema version " + file_version +
                                      " is older than any version this build reads (" +
                                      our_version + ")");
  }
  opened.file = h5::File();  // close the read-only handle before reopening in memory
  MPR_ASSIGN_OR_RETURN(opened.file, h5::File::OpenInMemoryCopy(path, verify_checksums));
  h5::Group root = opened.file.Root();
  while (major < kSchemaVersionMajor) {
    const UpgradeStep* step = nullptr;
    for (const UpgradeStep& s : UpgradeSteps()) {
      if (s.from_major == major && s.from_minor == minor) step = &s;
    }
    if (step == nullptr) {
      return Status::UnsupportedVersion(path + ": no upgrade path from schema version " +
                                        VersionText(major, minor) + " to " + our_version);
    }
    MPR_RETURN_IF_ERROR(
        step->apply(root, path)
            .WithContext(path + ": upgrading from schema version " + VersionText(major, minor)));
    major = step->to_major;
    minor = step->to_minor;
    MPR_RETURN_IF_ERROR(root.WriteAttribute("schema_version_major", static_cast<int32_t>(major)));
    MPR_RETURN_IF_ERROR(root.WriteAttribute("schema_version_minor", static_cast<int32_t>(minor)));
    opened.applied_steps.push_back(step->description);
  }
  return opened;
}

}  // namespace mpr::map::internal
