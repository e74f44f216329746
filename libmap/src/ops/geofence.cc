// Geofences for maptrim: lat/lon boxes and GeoJSON (Multi)Polygons with holes.
#include "mpr/map/ops/map_ops.h"

#include <cmath>
#include <string>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"

namespace mpr::map {
namespace {

using nlohmann::json;
using Ring = std::vector<std::pair<double, double>>;  // (lon, lat)

// Even-odd ray casting: a ray from the point towards +lon crosses the ring's edges an odd
// number of times iff the point is inside. The half-open test (yi > y) != (yj > y) counts a
// vertex lying exactly on the ray once, so rays through vertices are handled.
bool InsideRing(const Ring& ring, double lon, double lat) {
  bool inside = false;
  const size_t n = ring.size();
  for (size_t i = 0, j = n - 1; i < n; j = i++) {
    const double xi = ring[i].first, yi = ring[i].second;
    const double xj = ring[j].first, yj = ring[j].second;
    if ((yi > lat) != (yj > lat)) {
      const double x_cross = xi + (lat - yi) * (xj - xi) / (yj - yi);
      if (lon < x_cross) inside = !inside;
    }
  }
  return inside;
}

// `where` is a JSON path inside the document ("" = the top level, "features[2].geometry");
// ParseGeoJsonFence prefixes the source name.
std::string At(const std::string& where, const std::string& message) {
  return where.empty() ? message : where + ": " + message;
}
std::string Member(const std::string& where, const std::string& name) {
  return where.empty() ? name : where + "." + name;
}

Status ParseRing(const json& j, const std::string& where, Ring* ring) {
  if (!j.is_array()) return Status::ParseError(At(where, "a linear ring must be an array"));
  if (j.size() < 4) {
    return Status::ParseError(At(
        where, "a linear ring needs at least 4 positions (got " + std::to_string(j.size()) + ")"));
  }
  ring->clear();
  for (size_t k = 0; k < j.size(); ++k) {
    const json& p = j[k];
    const std::string pw = where + "[" + std::to_string(k) + "]";
    if (!p.is_array() || p.size() < 2 || !p[0].is_number() || !p[1].is_number()) {
      return Status::ParseError(At(pw, "a position must be [lon, lat(, alt)] numbers"));
    }
    const double lon = p[0].get<double>(), lat = p[1].get<double>();
    if (!std::isfinite(lon) || lon < -180.0 || lon > 180.0) {
      return Status::ParseError(At(pw, "longitude " + p[0].dump() + " is outside [-180, 180]"));
    }
    if (!std::isfinite(lat) || lat < -90.0 || lat > 90.0) {
      return Status::ParseError(At(pw, "latitude " + p[1].dump() + " is outside [-90, 90]"));
    }
    // An edge over more than half the globe in longitude is almost always a ring that crosses
    // the antimeridian (179 -> -179), which straight lon/lat edges would read as a band
    // 358 degrees wide: refused, naming the position, rather than fence the wrong frames.
    // (An edge from -180 to 180 runs along the antimeridian or a pole: a whole-world fence.)
    if (!ring->empty() && std::abs(lon - ring->back().first) > 180.0 &&
        !(std::abs(lon) == 180.0 && std::abs(ring->back().first) == 180.0)) {
      return Status::ParseError(
          At(pw, "the edge from longitude " + j[k - 1][0].dump() + " to " + p[0].dump() +
                     " spans more than 180 degrees: a ring that crosses the antimeridian must "
                     "be split at +-180 into a MultiPolygon (RFC 7946 3.1.9)"));
    }
    ring->emplace_back(lon, lat);
  }
  if (ring->front() != ring->back()) {
    return Status::ParseError(At(where, "linear ring is not closed (first position " +
                                            j.front().dump() + " != last " + j.back().dump() +
                                            ")"));
  }
  ring->pop_back();
  return Status::Ok();
}

Status ParsePolygonCoordinates(const json& j, const std::string& where, GeoPolygon* poly) {
  if (!j.is_array() || j.empty()) {
    return Status::ParseError(At(where, "Polygon coordinates must be a non-empty array of rings"));
  }
  poly->rings.clear();
  for (size_t r = 0; r < j.size(); ++r) {
    Ring ring;
    MPR_RETURN_IF_ERROR(ParseRing(j[r], where + "[" + std::to_string(r) + "]", &ring));
    poly->rings.push_back(std::move(ring));
  }
  return Status::Ok();
}

Status ParseGeometry(const json& g, const std::string& where, GeoFence* fence) {
  if (!g.is_object()) return Status::ParseError(At(where, "geometry must be an object"));
  auto type = g.find("type");
  if (type == g.end() || !type->is_string()) {
    return Status::ParseError(At(where, "missing string member 'type'"));
  }
  const std::string t = type->get<std::string>();
  if (t != "Polygon" && t != "MultiPolygon") {
    return Status::ParseError(At(where, "type '" + t + "' is not a Polygon or MultiPolygon"));
  }
  auto coords = g.find("coordinates");
  if (coords == g.end()) return Status::ParseError(At(where, "missing member 'coordinates'"));
  const std::string cw = Member(where, "coordinates");
  if (t == "Polygon") {
    GeoPolygon poly;
    MPR_RETURN_IF_ERROR(ParsePolygonCoordinates(*coords, cw, &poly));
    fence->polygons.push_back(std::move(poly));
    return Status::Ok();
  }
  if (!coords->is_array() || coords->empty()) {
    return Status::ParseError(At(cw, "MultiPolygon coordinates must be a non-empty array"));
  }
  for (size_t p = 0; p < coords->size(); ++p) {
    GeoPolygon poly;
    MPR_RETURN_IF_ERROR(
        ParsePolygonCoordinates((*coords)[p], cw + "[" + std::to_string(p) + "]", &poly));
    fence->polygons.push_back(std::move(poly));
  }
  return Status::Ok();
}

Status ParseFeature(const json& f, const std::string& where, GeoFence* fence) {
  auto geom = f.find("geometry");
  if (geom == f.end() || geom->is_null()) {
    return Status::ParseError(At(where, "Feature has no geometry"));
  }
  return ParseGeometry(*geom, Member(where, "geometry"), fence);
}

}  // namespace

Status GeoBox::Validate() const {
  auto bad = [](const char* field, double v, const char* range) {
    return Status::InvalidArgument(std::string(field) + " = " + Num(v) + " is outside " + range);
  };
  if (!(min_lat_deg >= -90.0 && min_lat_deg <= 90.0))
    return bad("min_lat_deg", min_lat_deg, "[-90, 90]");
  if (!(max_lat_deg >= -90.0 && max_lat_deg <= 90.0))
    return bad("max_lat_deg", max_lat_deg, "[-90, 90]");
  if (!(min_lon_deg >= -180.0 && min_lon_deg <= 180.0)) {
    return bad("min_lon_deg", min_lon_deg, "[-180, 180]");
  }
  if (!(max_lon_deg >= -180.0 && max_lon_deg <= 180.0)) {
    return bad("max_lon_deg", max_lon_deg, "[-180, 180]");
  }
  if (min_lat_deg > max_lat_deg) {
    return Status::InvalidArgument("min_lat_deg > max_lat_deg");
  }
  if (min_lon_deg > max_lon_deg) {
    return Status::InvalidArgument(
        "min_lon_deg > max_lon_deg (a box may not cross the "
        "antimeridian; use a MultiPolygon split at 180)");
  }
  return Status::Ok();
}

bool GeoBox::Contains(double lat_deg, double lon_deg) const {
  return lat_deg >= min_lat_deg && lat_deg <= max_lat_deg && lon_deg >= min_lon_deg &&
         lon_deg <= max_lon_deg;  // false for NaN
}

bool GeoFence::Contains(double lat_deg, double lon_deg) const {
  if (!std::isfinite(lat_deg) || !std::isfinite(lon_deg)) return false;
  for (const GeoPolygon& poly : polygons) {
    if (poly.rings.empty() || !InsideRing(poly.rings[0], lon_deg, lat_deg)) continue;
    bool in_hole = false;
    for (size_t h = 1; h < poly.rings.size() && !in_hole; ++h) {
      in_hole = InsideRing(poly.rings[h], lon_deg, lat_deg);
    }
    if (!in_hole) return true;
  }
  return false;
}

Result<GeoFence> ParseGeoJsonFence(const std::string& text, const std::string& source_name) {
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::parse_error& e) {  // nlohmann's message carries the byte position
    return Status::ParseError(source_name + ": not valid JSON: " + e.what());
  } catch (const json::exception& e) {  // A number out of range (1e400) is no parse_error.
    return Status::ParseError(source_name + ": not valid JSON: " + e.what());
  }
  if (!doc.is_object()) return Status::ParseError(source_name + ": top level must be an object");
  auto type = doc.find("type");
  if (type == doc.end() || !type->is_string()) {
    return Status::ParseError(source_name + ": missing string member 'type'");
  }
  GeoFence fence;
  fence.source = source_name;
  const std::string t = type->get<std::string>();
  if (t == "FeatureCollection") {
    auto features = doc.find("features");
    if (features == doc.end() || !features->is_array()) {
      return Status::ParseError(source_name + ": FeatureCollection needs an array 'features'");
    }
    for (size_t i = 0; i < features->size(); ++i) {
      const json& f = (*features)[i];
      const std::string where = "features[" + std::to_string(i) + "]";
      if (!f.is_object()) {
        return Status::ParseError(source_name + ": " + where + ": must be a Feature object");
      }
      MPR_RETURN_IF_ERROR(ParseFeature(f, where, &fence).WithContext(source_name));
    }
  } else if (t == "Feature") {
    MPR_RETURN_IF_ERROR(ParseFeature(doc, "", &fence).WithContext(source_name));
  } else {
    MPR_RETURN_IF_ERROR(ParseGeometry(doc, "", &fence).WithContext(source_name));
  }
  if (fence.polygons.empty()) {
    return Status::ParseError(source_name + ": no Polygon or MultiPolygon found");
  }
  return fence;
}

Result<GeoFence> ReadGeoJsonFenceFile(const std::string& path) {
  MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  return ParseGeoJsonFence(text, path);
}

}  // namespace mpr::map
