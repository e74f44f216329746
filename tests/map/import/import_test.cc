// Traversal import: manifests, OpenMPR layout, image lists/folders + GNSS, ground truth, the
// autodetecting loader and derived GNSS. Real files from /work/shared/datasets where possible.
#include "mpr/map/import/import.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/test_support.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/core/geodesy.h"
#include "mpr/map/import/derived_gnss.h"
#include "mpr/map/import/ground_truth.h"
#include "mpr/map/import/import_job.h"

namespace fs = std::filesystem;
using namespace mpr::map;
using namespace mpr::test;  // DatasetPath, HaveDataset, TempDir, WriteText

namespace {

std::string ReadText(const std::string& path) {
  Result<std::string> s = ReadFileToString(path);
  REQUIRE(s.ok());
  return *s;
}

// A small real-looking image (gradient) written as PNG.
void WritePng(const std::string& path, int w = 16, int h = 12, int type = CV_8UC3) {
  cv::Mat img(h, w, type);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (type == CV_8UC3) {
        img.at<cv::Vec3b>(y, x) = cv::Vec3b(x * 10, y * 10, 100);
      } else if (type == CV_16UC1) {
        img.at<uint16_t>(y, x) = static_cast<uint16_t>(1000 + x * y);
      } else {
        img.at<uint8_t>(y, x) = static_cast<uint8_t>(x + y);
      }
    }
  }
  REQUIRE(cv::imwrite(path, img));
}

std::string ErrorOf(const Status& s) {
  INFO(s.ToString());
  return s.message();
}

}  // namespace

// ---------------------------------------------------------------- manifest

TEST_CASE("Manifest round-trips every field", "[manifest]") {
  TempDir dir;
  fs::create_directories(dir.File("img"));
  Traversal t;
  t.name = "walk";
  t.source = dir.File("orig") + "; derived: gnss laid along track x (seed 1)";
  for (int k = 0; k < 4; ++k) {
    TraversalFrame f;
    f.id = k == 2 ? "frame, \"two\"" : k == 3 ? "#three\nlines" : "f" + std::to_string(k);
    f.timestamp_s = 1600000000.25 + k;
    f.color_path = dir.File("img/" + std::to_string(k) + "color.png");
    f.depth_path = dir.File("img/" + std::to_string(k) + "depth.png");
    WritePng(f.color_path);
    WritePng(f.depth_path, 16, 12, CV_16UC1);
    if (k != 1) {
      f.fix.lat_deg = -27.4772 + 1e-5 * k;
      f.fix.lon_deg = 153.0281;
      f.fix.alt_m = k == 3 ? kNaN : 12.5;
      f.fix.accuracy_m = 3.25;
    }
    t.frames.push_back(f);
  }
  // One frame's infrared lives outside the manifest folder: written absolute.
  TempDir other;
  t.frames[0].infrared_path = other.File("ir.png");
  WritePng(t.frames[0].infrared_path, 16, 12, CV_8UC1);
  const std::string path = dir.File("walk.csv");
  REQUIRE(WriteManifest(t, path).ok());
  const std::string text = ReadText(path);
  CHECK_THAT(text, Catch::Contains("# derived: gnss laid along track x (seed 1)"));
  CHECK_THAT(text, Catch::Contains("frame_id,timestamp_s,color,depth,infrared,lat_deg,lon_deg,"
                                   "alt_m,accuracy_m"));
  CHECK_THAT(text, Catch::Contains(",img/0color.png,"));    // relative under the manifest dir
  CHECK_THAT(text, Catch::Contains(other.File("ir.png")));  // absolute outside it
  CHECK_THAT(text, Catch::Contains("\"frame, \"\"two\"\"\""));
  Result<Traversal> back = ReadManifest(path);
  REQUIRE(back.ok());
  CHECK(back->name == "walk");
  // The name in the first line is a label: a manifest is named by its file's stem.
  {
    Traversal named = *back;
    named.name = "day_left";
    REQUIRE(WriteManifest(named, dir.File("left.csv")).ok());
    CHECK_THAT(ReadText(dir.File("left.csv")), Catch::Contains(", name day_left"));
    Result<Traversal> again = ReadManifest(dir.File("left.csv"));
    REQUIRE(again.ok());
    CHECK(again->name == "left");
  }
  CHECK_THAT(back->source, Catch::Contains("; derived: gnss laid along track x (seed 1)"));
  CHECK(DerivedNotes(*back).size() == 1);
  REQUIRE(back->frames.size() == t.frames.size());
  for (size_t k = 0; k < t.frames.size(); ++k) {
    const TraversalFrame &a = t.frames[k], &b = back->frames[k];
    CHECK(a.id == b.id);
    CHECK(a.timestamp_s == b.timestamp_s);  // exact: shortest round-trip formatting
    CHECK(a.color_path == b.color_path);
    CHECK(a.depth_path == b.depth_path);
    CHECK(a.infrared_path == b.infrared_path);
    CHECK(a.fix.valid() == b.fix.valid());
    if (a.fix.valid()) {
      CHECK(a.fix.lat_deg == b.fix.lat_deg);
      CHECK(a.fix.lon_deg == b.fix.lon_deg);
      CHECK((a.fix.alt_m == b.fix.alt_m || (std::isnan(a.fix.alt_m) && std::isnan(b.fix.alt_m))));
      CHECK(a.fix.accuracy_m == b.fix.accuracy_m);
    }
  }
  CHECK(back->warnings.empty());
  // Writing the read traversal gives the same file.
  REQUIRE(WriteManifest(*back, dir.File("walk2.csv")).ok());
  CHECK(ReadText(dir.File("walk2.csv")) == text);
}

TEST_CASE("Manifest: columns by header name, optional columns, quoting", "[manifest]") {
  TempDir dir;
  WritePng(dir.File("a.png"));
  WritePng(dir.File("b c.png"));
  WriteText(dir.File("m.csv"),
            "# a comment\n"
            "lon_deg,color,frame_id,lat_deg\r\n"
            "10.5,a.png,one,63.25\r\n"
            "\n"
            ",\"b c.png\",\"two\",\r\n");
  Result<Traversal> t = ReadManifest(dir.File("m.csv"));
  REQUIRE(t.ok());
  REQUIRE(t->frames.size() == 2);
  CHECK(t->frames[0].id == "one");
  CHECK(t->frames[0].fix.lat_deg == 63.25);
  CHECK(t->frames[0].fix.lon_deg == 10.5);
  CHECK(t->frames[1].color_path == dir.File("b c.png"));
  CHECK_FALSE(t->frames[1].fix.valid());
  CHECK(std::isnan(t->frames[0].timestamp_s));
  CHECK(t->NumFixes() == 1);
  // Lines ended by a bare CR (a classic Mac "CSV"): comments and blank lines end there too,
  // so no row after a comment is lost, and errors name the right line.
  WriteText(dir.File("cr.csv"),
            "# a comment\r"
            "lon_deg,color,frame_id,lat_deg\r"
            "# another\r"
            "10.5,a.png,one,63.25\r"
            "\r"
            ",\"b c.png\",\"two\",\r");
  Result<Traversal> cr = ReadManifest(dir.File("cr.csv"));
  INFO(cr.status().ToString());
  REQUIRE(cr.ok());
  REQUIRE(cr->frames.size() == 2);
  CHECK(cr->frames[1].id == "two");
  WriteText(dir.File("cr_bad.csv"), "# c\rframe_id,color\rx,a.png,3\r");
  Result<Traversal> bad = ReadManifest(dir.File("cr_bad.csv"));
  REQUIRE_FALSE(bad.ok());
  CHECK_THAT(bad.status().message(), Catch::Contains("cr_bad.csv:3: 3 fields"));
}

TEST_CASE("Manifest: bad input is an error naming file and line", "[manifest]") {
  TempDir dir;
  WritePng(dir.File("a.png"));
  WritePng(dir.File("b.png"));
  WriteText(dir.File("bad.png"), "this is not an image\n");
  const std::string m = dir.File("m.csv");
  struct Case {
    const char* name;
    std::string text;
    std::string expect;
  };
  const std::vector<Case> cases = {
      {"empty file", "", "empty manifest"},
      {"unknown column", "frame_id,color,speed\nx,a.png,3\n", "m.csv:1: unknown column 'speed'"},
      {"missing color", "frame_id,lat_deg,lon_deg\nx,1,2\n", "missing required column 'color'"},
      {"duplicate column", "frame_id,color,color\nx,a.png,a.png\n", "appears twice"},
      {"lat without lon", "frame_id,color,lat_deg\nx,a.png,1\n", "both be present"},
      {"field count", "frame_id,color\nx,a.png,3\n", "m.csv:2: 3 fields"},
      {"bad number", "frame_id,color,timestamp_s\nx,a.png,1s\n", "m.csv:2: column timestamp_s"},
      {"nan latitude", "frame_id,color,lat_deg,lon_deg\nx,a.png,nan,10\n",
       "m.csv:2: column lat_deg: 'nan'"},
      {"latitude out of range", "frame_id,color,lat_deg,lon_deg\nx,a.png,1,2\ny,b.png,95,10\n",
       "m.csv:3: latitude 95"},
      {"longitude out of range", "frame_id,color,lat_deg,lon_deg\nx,a.png,1,-190\n",
       "m.csv:2: longitude -190"},
      {"half a fix", "frame_id,color,lat_deg,lon_deg\nx,a.png,1,\n", "m.csv:2: latitude and"},
      {"duplicate id", "frame_id,color\nx,a.png\ny,b.png\nx,b.png\n",
       "m.csv:4: duplicate frame id 'x' (first at "},
      {"empty id", "frame_id,color\n,a.png\n", "m.csv:2: empty frame id"},
      {"empty color", "frame_id,color\nx,\n", "m.csv:2: empty color path"},
      {"missing image", "frame_id,color\nx,a.png\ny,nothere.png\n",
       "m.csv:3: color image '" + dir.File("nothere.png") + "' does not exist"},
      {"unreadable image", "frame_id,color\nx,bad.png\n", "m.csv:2: color image"},
      {"unreadable depth", "frame_id,color,depth\nx,a.png,bad.png\n", "m.csv:2: depth image"},
      {"empty traversal", "frame_id,color\n", "no frames"},
      {"unterminated quote", "frame_id,color\n\"x,a.png\n", "not terminated"},
  };
  for (const Case& c : cases) {
    SECTION(c.name) {
      WriteText(m, c.text);
      Result<Traversal> t = ReadManifest(m);
      REQUIRE_FALSE(t.ok());
      CHECK_THAT(ErrorOf(t.status()), Catch::Contains(c.expect));
      CHECK_THAT(t.status().message(), Catch::Contains("m.csv"));
    }
  }
  SECTION("unreadable image passes when image checks are off") {
    WriteText(m, "frame_id,color\nx,bad.png\n");
    LoadOptions o;
    o.check_images = false;
    CHECK(ReadManifest(m, o).ok());
  }
  SECTION("truncated image is caught by decode_images") {
    const std::string png = ReadText(dir.File("a.png"));
    WriteText(dir.File("trunc.png"), png.substr(0, png.size() / 2));
    WriteText(m, "frame_id,color\nx,trunc.png\n");
    CHECK(ReadManifest(m).ok());  // the header is fine
    LoadOptions o;
    o.decode_images = true;
    Result<Traversal> t = ReadManifest(m, o);
    REQUIRE_FALSE(t.ok());
    CHECK_THAT(t.status().message(), Catch::Contains("m.csv:2: color image"));
  }
  SECTION("non-monotonic timestamps are a warning") {
    WriteText(m, "frame_id,color,timestamp_s\nx,a.png,10\ny,b.png,9\n");
    Result<Traversal> t = ReadManifest(m);
    REQUIRE(t.ok());
    REQUIRE(t->warnings.size() == 1);
    CHECK_THAT(t->warnings[0], Catch::Contains("m.csv:3"));
    CHECK_THAT(t->warnings[0], Catch::Contains("non-monotonic"));
  }
  SECTION("missing file") {
    Result<Traversal> t = ReadManifest(dir.File("none.csv"));
    REQUIRE_FALSE(t.ok());
    CHECK_THAT(t.status().message(), Catch::Contains("none.csv"));
  }
}

TEST_CASE("Manifest and list: a missing image is an error unless check_exists is off",
          "[manifest]") {
  TempDir dir;
  WritePng(dir.File("a.png"));
  WriteText(dir.File("m.csv"), "frame_id,color\nx,a.png\ny,gone.png\n");
  WriteText(dir.File("l.txt"), "a.png\ngone.png\n");
  for (const std::string input : {"m.csv:3", "l.txt:2"}) {  // file and the line of gone.png
    INFO(input);
    const std::string file = input.substr(0, 5);
    Result<Traversal> strict = LoadTraversal(dir.File(file));
    REQUIRE_FALSE(strict.ok());
    CHECK_THAT(strict.status().message(), Catch::Contains(input + ": color image"));
    CHECK_THAT(strict.status().message(), Catch::Contains("gone.png' does not exist"));
    LoadOptions lenient;
    lenient.check_images = false;
    lenient.check_exists = false;
    REQUIRE(lenient.Validate().ok());
    Result<Traversal> t = LoadTraversal(dir.File(file), lenient);
    REQUIRE(t.ok());
    REQUIRE(t->frames.size() == 2);
    CHECK_THAT(t->frames[1].color_path, Catch::EndsWith("gone.png"));
  }
  LoadOptions contradictory;
  contradictory.check_exists = false;  // but check_images stays on
  CHECK_FALSE(contradictory.Validate().ok());
}

TEST_CASE("WriteManifest refuses invalid traversals", "[manifest]") {
  TempDir dir;
  Traversal t;
  CHECK_FALSE(WriteManifest(t, dir.File("x.csv")).ok());
  TraversalFrame f;
  f.id = "a";
  f.color_path = "/x.png";
  t.frames = {f, f};
  CHECK_THAT(WriteManifest(t, dir.File("x.csv")).message(), Catch::Contains("duplicate"));
  t.frames.pop_back();
  t.frames[0].fix.lat_deg = 100;
  t.frames[0].fix.lon_deg = 0;
  CHECK_FALSE(WriteManifest(t, dir.File("x.csv")).ok());
  CHECK_FALSE(fs::exists(dir.File("x.csv")));
}

// ---------------------------------------------------------------- image lists and folders

TEST_CASE("ImportImages: Gardens Point day_left list", "[images][real]") {
  if (!HaveDataset("gardens_point/day_left.txt")) return;
  ImageImportOptions o;
  o.images = DatasetPath("gardens_point/day_left.txt");
  Result<Traversal> t = ImportImages(o);
  REQUIRE(t.ok());
  REQUIRE(t->frames.size() == 200);
  CHECK(t->name == "day_left");
  CHECK(t->frames[0].id == "day_left/Image000.jpg");
  CHECK(t->frames[199].id == "day_left/Image199.jpg");
  CHECK(t->frames[7].color_path == DatasetPath("gardens_point/day_left/Image007.jpg"));
  CHECK(t->frames[7].timestamp_s == 7.0);
  CHECK(t->NumFixes() == 0);
  CHECK_FALSE(t->HasDepth());
  CHECK(t->warnings.empty());
  o.frame_interval_s = 0.5;
  Result<Traversal> half = ImportImages(o);
  REQUIRE(half.ok());
  CHECK(half->frames[7].timestamp_s == 3.5);
}

TEST_CASE("ImportImages: Corridor ref folder in natural order", "[images][real]") {
  if (!HaveDataset("corridor/ref")) return;
  ImageImportOptions o;
  o.images = DatasetPath("corridor/ref");
  Result<Traversal> t = ImportImages(o);
  REQUIRE(t.ok());
  REQUIRE(t->frames.size() == 111);
  CHECK(t->name == "ref");
  for (size_t k = 0; k < t->frames.size(); ++k) {
    char name[32];
    std::snprintf(name, sizeof(name), "%07zu.jpg", k);
    CHECK(t->frames[k].id == name);
  }
}

TEST_CASE("ImportImages: Nordland summer with its real GPS", "[images][real]") {
  if (!HaveDataset("nordland_64x32/gps_summer.csv")) return;
  ImageImportOptions o;
  o.images = DatasetPath("nordland_64x32/summer.txt");
  o.gnss_csv = DatasetPath("nordland_64x32/gps_summer.csv");
  Result<Traversal> t = ImportImages(o);
  REQUIRE(t.ok());
  REQUIRE(t->frames.size() == 1788);
  CHECK(t->NumFixes() == 1417);
  CHECK_FALSE(t->frames[0].fix.valid());  // images-00010.png has no GPS row
  // gps_summer.csv line 2: summer/images-00210.png,63.43698,10.40567 (frame 20).
  REQUIRE(t->frames[20].id == "summer/images-00210.png");
  CHECK(t->frames[20].fix.lat_deg == 63.43698);
  CHECK(t->frames[20].fix.lon_deg == 10.40567);
  // summer/images-01000.png,63.43144,10.72717 (frame 99).
  REQUIRE(t->frames[99].id == "summer/images-01000.png");
  CHECK(t->frames[99].fix.lat_deg == 63.43144);
  CHECK(t->frames[99].fix.lon_deg == 10.72717);
  // Last row: summer/images-17860.png,65.51078,13.37795.
  CHECK(t->frames.back().id == "summer/images-17880.png");
  bool found = false;
  for (const TraversalFrame& f : t->frames) {
    if (f.id == "summer/images-17860.png") {
      found = true;
      CHECK(f.fix.lat_deg == 65.51078);
      CHECK(f.fix.lon_deg == 13.37795);
    }
  }
  CHECK(found);
  CHECK(t->source == DatasetPath("nordland_64x32/summer.txt"));  // a path, nothing appended
  // The whole route projects into one zone continuously.
  std::vector<GnssFix> fixes;
  for (const TraversalFrame& f : t->frames) fixes.push_back(f.fix);
  Result<std::pair<int, bool>> zone = ChooseMapZone(fixes);
  REQUIRE(zone.ok());
  CHECK(zone->first == 33);  // median longitude of the route is past 12 E
  std::vector<double> e, n;
  CHECK(ProjectFixes(fixes, zone->first, zone->second, &e, &n).ok());
}

TEST_CASE("ImportImages: GNSS CSV rows name images, errors name file and line", "[images]") {
  TempDir dir;
  fs::create_directories(dir.File("imgs/sub"));
  std::string list;
  for (int k = 0; k < 4; ++k) {
    const std::string rel = "imgs/" + std::to_string(k) + ".png";
    WritePng(dir.File(rel));
    list += rel + "\n";
  }
  WriteText(dir.File("list.txt"), "# route order\n" + list + "\n");
  ImageImportOptions o;
  o.images = dir.File("list.txt");
  o.gnss_csv = dir.File("gps.csv");
  auto run = [&](const std::string& csv) {
    WriteText(dir.File("gps.csv"), csv);
    return ImportImages(o);
  };
  SECTION("matching by listed path, csv-relative path and file name; optional columns") {
    Result<Traversal> t =
        run("frame_file,lat_deg,lon_deg,alt_m,accuracy_m,timestamp_s\n"
            "imgs/0.png,1.5,2.5,10,3,100\n"
            "./imgs/1.png,1.6,2.6,,,101\n"  // normalised listed path
            "3.png,1.8,2.8,,4,99\n");       // by file name; timestamp goes backwards
    REQUIRE(t.ok());
    CHECK(t->NumFixes() == 3);
    CHECK(t->frames[0].fix.alt_m == 10);
    CHECK(t->frames[0].fix.accuracy_m == 3);
    CHECK(t->frames[0].timestamp_s == 100);
    CHECK_FALSE(t->frames[2].fix.valid());
    CHECK(std::isnan(t->frames[2].timestamp_s));  // no row: unknown time
    CHECK(t->frames[3].fix.lat_deg == 1.8);
    REQUIRE(t->warnings.size() == 1);
    CHECK_THAT(t->warnings[0], Catch::Contains("non-monotonic"));
  }
  SECTION("errors") {
    struct Case {
      std::string csv, expect;
    };
    const std::vector<Case> cases = {
        {"", "empty GNSS file"},
        {"frame_file,lat_deg\nimgs/0.png,1\n", "missing GNSS column 'lon_deg'"},
        {"frame_file,lat_deg,lon_deg,speed\nimgs/0.png,1,2,3\n", "gps.csv:1: unknown GNSS column"},
        {"frame_file,lat_deg,lon_deg\nimgs/9.png,1,2\n",
         "gps.csv:2: frame_file 'imgs/9.png' "
         "names no image"},
        {"frame_file,lat_deg,lon_deg\nother/0.png,1,2\n", "gps.csv:2: frame_file 'other/0.png'"},
        {"frame_file,lat_deg,lon_deg\nimgs/0.png,1,2\nimgs/0.png,1,2\n",
         "gps.csv:3: second GNSS row"},
        {"frame_file,lat_deg,lon_deg\nimgs/0.png,91,2\n", "gps.csv:2: latitude 91"},
        {"frame_file,lat_deg,lon_deg\nimgs/0.png,NaN,2\n", "gps.csv:2: lat_deg 'NaN'"},
        {"frame_file,lat_deg,lon_deg\nimgs/0.png,,2\n", "gps.csv:2: lat_deg ''"},
        {"frame_file,lat_deg,lon_deg\nimgs/0.png,1\n", "gps.csv:2: 2 fields"},
    };
    for (const Case& c : cases) {
      Result<Traversal> t = run(c.csv);
      INFO(c.csv);
      REQUIRE_FALSE(t.ok());
      CHECK_THAT(ErrorOf(t.status()), Catch::Contains(c.expect));
    }
  }
  SECTION("ambiguous file name") {
    WritePng(dir.File("imgs/sub/0.png"));
    WriteText(dir.File("list.txt"), list + "imgs/sub/0.png\n");
    Result<Traversal> t = run("frame_file,lat_deg,lon_deg\n0.png,1,2\n");
    REQUIRE_FALSE(t.ok());
    CHECK_THAT(t.status().message(), Catch::Contains("several images"));
  }
}

TEST_CASE("ImportImages: list errors, depth and infrared pairing", "[images]") {
  TempDir dir;
  for (int k = 0; k < 3; ++k) {
    WritePng(dir.File("c" + std::to_string(k) + ".png"));
    WritePng(dir.File("d" + std::to_string(k) + ".png"), 16, 12, CV_16UC1);
    WritePng(dir.File("i" + std::to_string(k) + ".png"), 16, 12, CV_8UC1);
  }
  WriteText(dir.File("color.txt"), "c0.png\nc1.png\nc2.png\n");
  WriteText(dir.File("depth.txt"), "d0.png\nd1.png\nd2.png\n");
  WriteText(dir.File("ir.txt"), "i0.png\ni1.png\ni2.png\n");
  WriteText(dir.File("ir2.txt"), "i0.png\ni1.png\n");
  ImageImportOptions o;
  o.images = dir.File("color.txt");
  o.depth = dir.File("depth.txt");
  o.infrared = dir.File("ir.txt");
  o.load.decode_images = true;
  Result<Traversal> t = ImportImages(o);
  REQUIRE(t.ok());
  CHECK(t->HasDepth());
  CHECK(t->HasInfrared());
  CHECK(t->frames[2].depth_path == dir.File("d2.png"));
  CHECK(t->frames[1].infrared_path == dir.File("i1.png"));
  o.infrared = dir.File("ir2.txt");
  Result<Traversal> mismatch = ImportImages(o);
  REQUIRE_FALSE(mismatch.ok());
  CHECK_THAT(mismatch.status().message(), Catch::Contains("2 infrared images"));
  o.infrared.clear();
  WriteText(dir.File("depth.txt"), "d0.png\nc1.png\nd2.png\n");  // color (3 channels) as depth
  Result<Traversal> bad_depth = ImportImages(o);
  REQUIRE_FALSE(bad_depth.ok());
  CHECK_THAT(bad_depth.status().message(), Catch::Contains("depth.txt:2"));
  o.depth.clear();
  WriteText(dir.File("color.txt"), "c0.png\nc1.png\n\nc0.png\n");
  Result<Traversal> dup = ImportImages(o);
  REQUIRE_FALSE(dup.ok());
  CHECK_THAT(dup.status().message(), Catch::Contains("color.txt:4: duplicate frame id 'c0.png'"));
  WriteText(dir.File("color.txt"), "c0.png\nmissing.png\n");
  Result<Traversal> missing = ImportImages(o);
  REQUIRE_FALSE(missing.ok());
  CHECK_THAT(missing.status().message(), Catch::Contains("color.txt:2: color image"));
  CHECK_THAT(missing.status().message(), Catch::Contains("does not exist"));
  WriteText(dir.File("color.txt"), "# nothing\n\n");
  Result<Traversal> empty = ImportImages(o);
  REQUIRE_FALSE(empty.ok());
  CHECK_THAT(empty.status().message(), Catch::Contains("no entries"));
  ImageImportOptions bad;
  CHECK_THAT(bad.Validate().message(), Catch::Contains("images"));
  bad.images = "x";
  bad.frame_interval_s = 0;
  CHECK_THAT(bad.Validate().message(), Catch::Contains("frame_interval_s"));
  TempDir empty_dir;
  o.images = empty_dir.path();
  CHECK_THAT(ImportImages(o).status().message(), Catch::Contains("no image files"));
}

// ---------------------------------------------------------------- OpenMPR layout

namespace {

// Builds an OpenMPR-layout folder from the real 7-Scenes RGB-D frames: color converted to PNG,
// the real 16-bit depth PNG copied, and a fake infrared image (the grey of the color image: the
// fixture has no infrared; this tests the layout, not the modality). Prefixes 1, 2, 10, ... so
// numeric and lexicographic order differ. Returns the frames' source color files in route order.
std::vector<std::string> MakeOpenMprFolder(const std::string& dir, const std::string& of_txt) {
  const std::vector<std::string> src = {"seq-01/frame-000000", "seq-01/frame-000001",
                                        "seq-01/frame-000002", "seq-03/frame-000000"};
  const std::vector<std::string> prefixes = {"1", "2", "10", "11"};
  fs::create_directories(dir);
  for (size_t k = 0; k < src.size(); ++k) {
    const std::string base = DatasetPath("sevenscenes_stairs_mini/" + src[k]);
    cv::Mat color = cv::imread(base + ".color.jpg", cv::IMREAD_COLOR);
    REQUIRE(!color.empty());
    REQUIRE(cv::imwrite(dir + "/" + prefixes[k] + "color.png", color));
    fs::copy_file(base + ".depth.png", dir + "/" + prefixes[k] + "depth.png");
    cv::Mat grey;
    cv::cvtColor(color, grey, cv::COLOR_BGR2GRAY);
    REQUIRE(cv::imwrite(dir + "/" + prefixes[k] + "rightIR.png", grey));
  }
  WriteText(dir + "/of.txt", of_txt);
  return src;
}

// Positional layout of the authors' files: index, lat, lon, (2 unused), key flag, ground truth.
const char* kQueryOfTxt =
    "1\t3016.12340\t12009.87650\t0\t0\t0\t3\n"
    "2\t3016.12400\t12009.87700\t0\t0\t1\t-1\n"
    "3\t3016.12500\t12009.87800\t0\t0\t1\t1\n"
    "4\t-3016.12600\t-12009.87900\t0\t0\t0\t4\n";

}  // namespace

TEST_CASE("ImportOpenMpr on a folder built from real RGB-D frames", "[openmpr][real]") {
  if (!HaveDataset("sevenscenes_stairs_mini/seq-01/frame-000000.depth.png")) return;
  TempDir tmp;
  const std::string dir = tmp.File("query");
  MakeOpenMprFolder(dir, kQueryOfTxt);
  LoadOptions o;
  o.decode_images = true;  // also checks the depth PNGs are one 16-bit channel
  Result<Traversal> t = ImportOpenMpr(dir, o);
  REQUIRE(t.ok());
  REQUIRE(t->frames.size() == 4);
  CHECK(t->name == "query");
  // Numeric prefix order 1, 2, 10, 11 (not "1", "10", "11", "2").
  CHECK(t->frames[0].id == "1color.png");
  CHECK(t->frames[1].id == "2color.png");
  CHECK(t->frames[2].id == "10color.png");
  CHECK(t->frames[3].id == "11color.png");
  CHECK(t->frames[2].depth_path == dir + "/10depth.png");
  CHECK(t->frames[2].infrared_path == dir + "/10rightIR.png");
  CHECK(t->HasDepth());
  CHECK(t->HasInfrared());
  CHECK(t->frames[3].timestamp_s == 3.0);
  // ddmm.mmmm: 30 deg 16.1234 min, 120 deg 9.8765 min; the last row is south/west.
  CHECK(t->frames[0].fix.lat_deg == Approx(30.0 + 16.1234 / 60.0).epsilon(1e-14));
  CHECK(t->frames[0].fix.lon_deg == Approx(120.0 + 9.8765 / 60.0).epsilon(1e-14));
  CHECK(t->frames[3].fix.lat_deg == Approx(-(30.0 + 16.126 / 60.0)).epsilon(1e-14));
  CHECK(t->frames[3].fix.lon_deg == Approx(-(120.0 + 9.879 / 60.0)).epsilon(1e-14));
  // Ground truth from the same of.txt: 1-based -> 0-based, -1 = not in map.
  Result<GroundTruth> gt = ReadGroundTruth(dir + "/of.txt", 4);
  REQUIRE(gt.ok());
  CHECK(gt->true_db[0] == std::vector<int64_t>{2});
  CHECK(gt->true_db[1].empty());
  CHECK(gt->true_db[2] == std::vector<int64_t>{0});
  CHECK(gt->true_db[3] == std::vector<int64_t>{3});
  CHECK_FALSE(gt->InMap(1));
  CHECK(gt->Accepts(0, 4, 2));
  CHECK_FALSE(gt->Accepts(1, 0, 100));
  // The loader detects the layout.
  Result<Traversal> auto_t = LoadTraversal(dir);
  REQUIRE(auto_t.ok());
  CHECK(auto_t->frames.size() == 4);
  // Round trip through a manifest keeps the fixes exactly.
  REQUIRE(WriteManifest(*t, tmp.File("q.csv")).ok());
  Result<Traversal> m = LoadTraversal(tmp.File("q.csv"));
  REQUIRE(m.ok());
  CHECK(m->frames[3].fix.lat_deg == t->frames[3].fix.lat_deg);
  CHECK(m->frames[2].infrared_path == t->frames[2].infrared_path);
}

TEST_CASE("ImportOpenMpr: header layout and strict errors", "[openmpr][real]") {
  if (!HaveDataset("sevenscenes_stairs_mini/seq-01/frame-000000.depth.png")) return;
  TempDir tmp;
  const std::string dir = tmp.File("db");
  MakeOpenMprFolder(dir, "");
  auto run = [&](const std::string& of) {
    WriteText(dir + "/of.txt", of);
    return ImportOpenMpr(dir);
  };
  SECTION("header names") {
    Result<Traversal> t =
        run("index\tlatitude\tlongitude\tkey\n"
            "1\t3016.1\t12009.8\t1\n2\t3016.2\t12009.9\t0\n3\t\t\t0\n4\t3016.3\t12009.7\t0\n");
    REQUIRE(t.ok());
    CHECK_FALSE(t->frames[2].fix.valid());  // empty lat/lon = no fix
    CHECK(t->NumFixes() == 3);
    CHECK(t->warnings.empty());
    // A database of.txt has no ground-truth column.
    Result<GroundTruth> gt = ReadGroundTruth(dir + "/of.txt");
    REQUIRE_FALSE(gt.ok());
    CHECK_THAT(gt.status().message(), Catch::Contains("of.txt:2: no ground-truth column"));
    Result<Traversal> zero =
        run("1\t3016.1\t12009.8\n2\t0.0\t0.0000\n3\t3016.1\t12009.8\n4\t3016.1\t12009.8\n");
    REQUIRE(zero.ok());
    CHECK_FALSE(zero->frames[1].fix.valid());
    REQUIRE(zero->warnings.size() == 1);
    CHECK_THAT(zero->warnings[0], Catch::Contains("of.txt:2 (2color.png): latitude and longitude "
                                                  "are both 0"));
  }
  struct Case {
    std::string of, expect;
  };
  const std::vector<Case> cases = {
      {"1\t3016.1\t12009.8\n2\t3016.1\t12009.8\n", "2 rows, but"},
      {"1\t3016.1\t12009.8\n2\t3016.1\t12009.8\n3\t3016.1\t12009.8\n4\t3061.0\t12009.8\n",
       "of.txt:4: latitude: NMEA value 3061 has minutes"},
      {"1\t3016.1\t12009.8\n2\t3016.1\n3\t3016.1\t12009.8\n4\t3016.1\t12009.8\n",
       "of.txt:2: 2 tab-separated fields"},
      {"1\t3016.1\t12009.8\n2\tabc\t12009.8\n3\t3016.1\t12009.8\n4\t3016.1\t12009.8\n",
       "of.txt:2: latitude 'abc' is not a number"},
      {"1\t3016.1\t18109.8\n2\t3016.1\t12009.8\n3\t3016.1\t12009.8\n4\t3016.1\t12009.8\n",
       "of.txt:1: longitude"},
      {"1\t3016.1\t12009.8\t0\t0\t2\t1\n2\t3016.1\t12009.8\t0\t0\t0\t1\n"
       "3\t3016.1\t12009.8\t0\t0\t0\t1\n4\t3016.1\t12009.8\t0\t0\t0\t1\n",
       "of.txt:1: key-position flag '2'"},
      {"1\t3016.1\t12009.8\t0\t0\t0\t0\n2\t3016.1\t12009.8\t0\t0\t0\t1\n"
       "3\t3016.1\t12009.8\t0\t0\t0\t1\n4\t3016.1\t12009.8\t0\t0\t0\t1\n",
       "of.txt:1: ground-truth index '0'"},
      {"lat\tlon\n3016.1\n", "of.txt:2: 1 fields, but the header has 2"},
  };
  for (const Case& c : cases) {
    Result<Traversal> t = run(c.of);
    INFO(c.of);
    REQUIRE_FALSE(t.ok());
    CHECK_THAT(ErrorOf(t.status()), Catch::Contains(c.expect));
  }
  SECTION("missing depth for one prefix") {
    // A valid folder first, then the damage.
    REQUIRE(run("1\t3016.1\t12009.8\n2\t3016.1\t12009.8\n3\t3016.1\t12009.8\n4\t3016.1\t12009.8\n")
                .ok());
    fs::remove(dir + "/10depth.png");
    Result<Traversal> t = ImportOpenMpr(dir);
    REQUIRE_FALSE(t.ok());
    CHECK_THAT(t.status().message(), Catch::Contains("10color.png has no matching 10depth.png"));
  }
  SECTION("IR without color") {
    // A valid folder first, then the damage.
    REQUIRE(run("1\t3016.1\t12009.8\n2\t3016.1\t12009.8\n3\t3016.1\t12009.8\n4\t3016.1\t12009.8\n")
                .ok());
    fs::copy_file(dir + "/1rightIR.png", dir + "/12rightIR.png");
    Result<Traversal> t = ImportOpenMpr(dir);
    REQUIRE_FALSE(t.ok());
    CHECK_THAT(t.status().message(), Catch::Contains("no 12color.png"));
  }
  SECTION("prefixes with the same numeric order") {
    // A valid folder first, then the damage.
    REQUIRE(run("1\t3016.1\t12009.8\n2\t3016.1\t12009.8\n3\t3016.1\t12009.8\n4\t3016.1\t12009.8\n")
                .ok());
    for (const char* kind : {"color", "depth", "rightIR"}) {
      fs::copy_file(dir + "/2" + kind + ".png", dir + "/02" + kind + ".png");
    }
    Result<Traversal> t = ImportOpenMpr(dir);
    REQUIRE_FALSE(t.ok());
    CHECK_THAT(t.status().message(), Catch::Contains("same numeric order"));
  }
  SECTION("no of.txt") {
    fs::remove(dir + "/of.txt");
    Result<Traversal> t = ImportOpenMpr(dir);
    REQUIRE_FALSE(t.ok());
    CHECK_THAT(t.status().message(), Catch::Contains("no of.txt"));
  }
}

// ---------------------------------------------------------------- ground truth

TEST_CASE("ReadGroundTruth: real dataset files", "[gt][real]") {
  if (!HaveDataset("gardens_point/gt_same_index.csv")) return;
  Result<GroundTruth> gp = ReadGroundTruth(DatasetPath("gardens_point/gt_same_index.csv"), 200);
  REQUIRE(gp.ok());
  REQUIRE(gp->num_queries() == 200);
  for (size_t q = 0; q < 200; ++q) REQUIRE(gp->true_db[q] == std::vector<int64_t>{int64_t(q)});
  CHECK(gp->Accepts(50, 55, 5));
  CHECK_FALSE(gp->Accepts(50, 56, 5));
  CHECK(gp->Accepts(50, 45, 5));
  CHECK(gp->Distance(50, 40) == 10);
  // Size from the file.
  Result<GroundTruth> gp0 = ReadGroundTruth(DatasetPath("gardens_point/gt_same_index.csv"));
  REQUIRE(gp0.ok());
  CHECK(gp0->num_queries() == 200);
  // More queries than the file has = error naming the first missing one.
  Result<GroundTruth> more = ReadGroundTruth(DatasetPath("gardens_point/gt_same_index.csv"), 201);
  REQUIRE_FALSE(more.ok());
  CHECK_THAT(more.status().message(), Catch::Contains("no row for query 200"));
  Result<GroundTruth> fewer = ReadGroundTruth(DatasetPath("gardens_point/gt_same_index.csv"), 100);
  REQUIRE_FALSE(fewer.ok());
  CHECK_THAT(fewer.status().message(), Catch::Contains("gt_same_index.csv:102: query index 100"));

  if (!HaveDataset("corridor/gt_vprbench_pm2.csv")) return;
  Result<GroundTruth> cor = ReadGroundTruth(DatasetPath("corridor/gt_vprbench_pm2.csv"), 111, 111);
  REQUIRE(cor.ok());
  CHECK(cor->true_db[0] == std::vector<int64_t>{0, 1, 2});
  CHECK(cor->true_db[3] == std::vector<int64_t>{1, 2, 3, 4, 5});
  CHECK(cor->true_db[110] == std::vector<int64_t>{108, 109, 110});
  CHECK(cor->Accepts(3, 5, 0));
  CHECK_FALSE(cor->Accepts(3, 6, 0));
  CHECK(cor->Accepts(3, 6, 1));
  Result<GroundTruth> small_db =
      ReadGroundTruth(DatasetPath("corridor/gt_vprbench_pm2.csv"), 111, 100);
  REQUIRE_FALSE(small_db.ok());
  CHECK_THAT(small_db.status().message(), Catch::Contains("database index 100"));
}

TEST_CASE("ReadGroundTruth: CSV variants and errors", "[gt]") {
  TempDir dir;
  const std::string p = dir.File("gt.csv");
  WriteText(p, "# comment\nquery_index,db_index\n0,3 4\n1\n2,-1\n3,7,6,6\n");
  Result<GroundTruth> gt = ReadGroundTruth(p, 4);
  REQUIRE(gt.ok());
  CHECK(gt->true_db[0] == std::vector<int64_t>{3, 4});
  CHECK(gt->true_db[1].empty());
  CHECK(gt->true_db[2].empty());
  CHECK(gt->true_db[3] == std::vector<int64_t>{6, 7});
  CHECK_FALSE(gt->Accepts(1, 0, 5));
  CHECK(gt->Distance(1, 0) == -1);
  CHECK_FALSE(gt->Accepts(9, 0, 5));
  REQUIRE(WriteGroundTruth(*gt, dir.File("out.csv")).ok());
  Result<GroundTruth> back = ReadGroundTruth(dir.File("out.csv"), 4);
  REQUIRE(back.ok());
  CHECK(back->true_db == gt->true_db);
  struct Case {
    std::string text, expect;
  };
  const std::vector<Case> cases = {
      {"0,1\n2,3\n", "no row for query 1"},
      // One huge index: the first missing query is named before anything is allocated.
      {"0,1\n5000000000,3\n", "no row for query 1"},
      {"0,1\n1,2\n0,3\n", "gt.csv:3: query 0 listed again (first at line 1)"},
      {"0,x\n", "gt.csv:1: 'x' is not an integer"},
      {"0,-2\n", "gt.csv:1: negative database index"},
      {"-1,2\n", "gt.csv:1: negative query index"},
      {"# only comments\n", "no rows"},
  };
  for (const Case& c : cases) {
    WriteText(p, c.text);
    Result<GroundTruth> r = ReadGroundTruth(p);
    INFO(c.text);
    REQUIRE_FALSE(r.ok());
    CHECK_THAT(ErrorOf(r.status()), Catch::Contains(c.expect));
  }
  CHECK_FALSE(ReadGroundTruth(dir.File("none.csv")).ok());
}

// ---------------------------------------------------------------- loader

TEST_CASE("LoadTraversal detects every layout and explains failures", "[loader]") {
  TempDir dir;
  fs::create_directories(dir.File("imgs"));
  WritePng(dir.File("imgs/2.png"));
  WritePng(dir.File("imgs/10.png"));
  WriteText(dir.File("list.txt"), "imgs/10.png\nimgs/2.png\n");
  Result<Traversal> folder = LoadTraversal(dir.File("imgs"));
  REQUIRE(folder.ok());
  CHECK(folder->frames[0].id == "2.png");  // natural order
  Result<Traversal> list = LoadTraversal(dir.File("list.txt"));
  REQUIRE(list.ok());
  CHECK(list->frames[0].id == "imgs/10.png");  // list order is route order
  REQUIRE(WriteManifest(*list, dir.File("m.csv")).ok());
  Result<Traversal> manifest = LoadTraversal(dir.File("m.csv"));
  REQUIRE(manifest.ok());
  CHECK(manifest->frames.size() == 2);
  CHECK(manifest->source == dir.File("m.csv"));
  WriteText(dir.File("gps.csv"), "frame_file,lat_deg,lon_deg\nimgs/2.png,1,2\n");
  Result<Traversal> gps = LoadTraversal(dir.File("gps.csv"));
  REQUIRE_FALSE(gps.ok());
  CHECK_THAT(gps.status().message(), Catch::Contains("not a traversal manifest"));
  CHECK_THAT(gps.status().message(), Catch::Contains("--gnss"));
  Result<Traversal> none = LoadTraversal(dir.File("nothing"));
  REQUIRE_FALSE(none.ok());
  CHECK(none.status().code() == StatusCode::kNotFound);
  fs::create_directories(dir.File("empty"));
  Result<Traversal> empty = LoadTraversal(dir.File("empty"));
  REQUIRE_FALSE(empty.ok());
  CHECK_THAT(empty.status().message(), Catch::Contains("OpenMPR layout"));
  CHECK_THAT(empty.status().message(), Catch::Contains("image folder"));
  WriteText(dir.File("junk.txt"), "not/an/image.png\n");
  Result<Traversal> junk = LoadTraversal(dir.File("junk.txt"));
  REQUIRE_FALSE(junk.ok());
  CHECK_THAT(junk.status().message(), Catch::Contains("junk.txt:1"));
  CHECK_THAT(junk.status().message(), Catch::Contains("read as an image list"));
}

// ---------------------------------------------------------------- derived GNSS

namespace {
std::string TrackPath() {
  return DatasetPath("gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv");
}
}  // namespace

TEST_CASE("ReadGnssTrack reads a real receiver log", "[derived][real]") {
  if (!HaveDataset("gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv")) return;
  Result<GnssTrack> track = ReadGnssTrack(TrackPath());
  REQUIRE(track.ok());
  CHECK(track->fixes.size() > 1000);
  CHECK(track->fixes[0].lat_deg == 58.9591828);
  CHECK(track->fixes[0].lon_deg == 5.7288390);
  CHECK(track->utc_unix_s[0] == 1439649908.0);
  // summary.json: length_m 8996 (the log's own odometer); geodesic sum of the fixes is close.
  CHECK(track->length_m() == Approx(8996).epsilon(0.05));
  for (size_t i = 1; i < track->arc_length_m.size(); ++i) {
    REQUIRE(track->arc_length_m[i] >= track->arc_length_m[i - 1]);
  }
  TempDir dir;
  WriteText(dir.File("t.csv"), "utc_unix_s,lat,lon\n1,10,20\n");
  CHECK_THAT(ReadGnssTrack(dir.File("t.csv")).status().message(), Catch::Contains("at least 2"));
  WriteText(dir.File("t.csv"), "utc_unix_s,lat,lon\n1,10,20\n2,100,20\n");
  CHECK_THAT(ReadGnssTrack(dir.File("t.csv")).status().message(), Catch::Contains("t.csv:3"));
  WriteText(dir.File("t.csv"), "a,b\n1,2\n");
  CHECK_FALSE(ReadGnssTrack(dir.File("t.csv")).ok());
}

TEST_CASE("DeriveGnssFromTrack: same route, same positions, deterministic", "[derived][real]") {
  if (!HaveDataset("gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv") ||
      !HaveDataset("gardens_point/day_right.txt")) {
    return;
  }
  Result<GnssTrack> track = ReadGnssTrack(TrackPath());
  REQUIRE(track.ok());
  ImageImportOptions o;
  o.images = DatasetPath("gardens_point/day_left.txt");
  Result<Traversal> left = ImportImages(o);
  o.images = DatasetPath("gardens_point/day_right.txt");
  Result<Traversal> right = ImportImages(o);
  REQUIRE(left.ok());
  REQUIRE(right.ok());
  DeriveTrackOptions d;
  d.seed = 17;
  REQUIRE(DeriveGnssFromTrack(*track, d, &*left).ok());
  REQUIRE(DeriveGnssFromTrack(*track, d, &*right).ok());
  REQUIRE(left->NumFixes() == 200);
  for (size_t i = 0; i < 200; ++i) {
    REQUIRE(left->frames[i].fix.lat_deg == right->frames[i].fix.lat_deg);
    REQUIRE(left->frames[i].fix.lon_deg == right->frames[i].fix.lon_deg);
  }
  // Consecutive frames are speed * interval = 1.4 m apart along the track (less where the
  // track turns between samples: the chord is never longer than the arc).
  double total = 0;
  for (size_t i = 1; i < 200; ++i) {
    const GnssFix &a = left->frames[i - 1].fix, &b = left->frames[i].fix;
    const double step = GeodesicDistanceM(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg);
    REQUIRE(step <= 1.4 + 1e-6);
    total += step;
  }
  CHECK(total > 0.8 * 1.4 * 199);
  CHECK(std::isnan(left->frames[0].fix.accuracy_m));
  std::vector<std::string> notes = DerivedNotes(*left);
  REQUIRE(notes.size() == 1);
  CHECK_THAT(notes[0], Catch::StartsWith("derived: gnss laid along track"));
  CHECK_THAT(notes[0], Catch::Contains("seed 17"));
  // Another seed starts elsewhere; seed 0 at the track's first sample.
  Result<Traversal> other = ImportImages(o);
  REQUIRE(other.ok());
  d.seed = 18;
  REQUIRE(DeriveGnssFromTrack(*track, d, &*other).ok());
  CHECK(other->frames[0].fix.lat_deg != left->frames[0].fix.lat_deg);
  d.seed = 0;
  REQUIRE(DeriveGnssFromTrack(*track, d, &*other).ok());
  CHECK(other->frames[0].fix.lat_deg == Approx(track->fixes[0].lat_deg).margin(1e-12));
  // Fit to the track: the last frame lands on the last sample.
  d.fit_to_track = true;
  REQUIRE(DeriveGnssFromTrack(*track, d, &*other).ok());
  CHECK(GeodesicDistanceM(other->frames.back().fix.lat_deg, other->frames.back().fix.lon_deg,
                          track->fixes.back().lat_deg, track->fixes.back().lon_deg) < 1e-6);
  // Too long for the track.
  d.fit_to_track = false;
  d.speed_mps = 100;
  Status too_long = DeriveGnssFromTrack(*track, d, &*other);
  REQUIRE_FALSE(too_long.ok());
  CHECK_THAT(too_long.message(), Catch::Contains("longer than track"));
  d.speed_mps = -1;
  CHECK_THAT(DeriveGnssFromTrack(*track, d, &*other).message(), Catch::Contains("speed_mps"));
}

TEST_CASE("AddGnssNoise: seeded, correlated, with the requested sigma", "[derived]") {
  // 20000 frames at one position on a central meridian (UTM scale 0.9996), 1 s apart.
  Traversal t;
  t.source = "synthetic";
  for (int k = 0; k < 20000; ++k) {
    TraversalFrame f;
    f.id = std::to_string(k);
    f.timestamp_s = k;
    f.color_path = "/x.png";
    if (k % 10 != 3) {
      f.fix.lat_deg = 50.0;
      f.fix.lon_deg = 9.0;
    }
    t.frames.push_back(f);
  }
  GnssNoiseOptions o;
  o.sigma_m = 4.0;
  o.correlation_time_s = 5.0;
  o.seed = 99;
  Traversal a = t, b = t, c = t;
  REQUIRE(AddGnssNoise(o, &a).ok());
  REQUIRE(AddGnssNoise(o, &b).ok());
  o.seed = 100;
  REQUIRE(AddGnssNoise(o, &c).ok());
  CHECK(a.NumFixes() == t.NumFixes());
  size_t same_as_b = 0, same_as_c = 0;
  for (size_t k = 0; k < a.frames.size(); ++k) {
    same_as_b += a.frames[k].fix.lat_deg == b.frames[k].fix.lat_deg ||
                 (std::isnan(a.frames[k].fix.lat_deg) && std::isnan(b.frames[k].fix.lat_deg));
    same_as_c += a.frames[k].fix.lat_deg == c.frames[k].fix.lat_deg;
  }
  CHECK(same_as_b == a.frames.size());   // deterministic
  CHECK(same_as_c == 0);                 // another seed, other noise
  CHECK_FALSE(a.frames[3].fix.valid());  // no fix stays no fix
  CHECK(a.frames[0].fix.accuracy_m == Approx(4.0 * std::sqrt(2.0)));
  // Statistics of the east/north displacement.
  Result<UtmPoint> origin = ToUtm(50.0, 9.0, 32, true);
  REQUIRE(origin.ok());
  std::vector<double> dx, dy;
  std::vector<size_t> idx;
  for (size_t k = 0; k < a.frames.size(); ++k) {
    if (!a.frames[k].fix.valid()) continue;
    Result<UtmPoint> p = ToUtm(a.frames[k].fix.lat_deg, a.frames[k].fix.lon_deg, 32, true);
    REQUIRE(p.ok());
    dx.push_back((p->easting_m - origin->easting_m) / 0.9996);
    dy.push_back((p->northing_m - origin->northing_m) / 0.9996);
    idx.push_back(k);
  }
  auto mean = [](const std::vector<double>& v) {
    return std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  };
  auto stddev = [&](const std::vector<double>& v) {
    const double m = mean(v);
    double s = 0;
    for (double x : v) s += (x - m) * (x - m);
    return std::sqrt(s / (v.size() - 1));
  };
  CHECK(stddev(dx) == Approx(4.0).epsilon(0.05));
  CHECK(stddev(dy) == Approx(4.0).epsilon(0.05));
  CHECK(std::abs(mean(dx)) < 0.3);
  CHECK(std::abs(mean(dy)) < 0.3);
  // Lag-1 autocorrelation exp(-1/5) = 0.819 over consecutive frames that both have a fix.
  double num = 0, den = 0;
  const double mx = mean(dx);
  for (size_t i = 1; i < dx.size(); ++i) {
    if (idx[i] != idx[i - 1] + 1) continue;
    num += (dx[i] - mx) * (dx[i - 1] - mx);
    den += (dx[i] - mx) * (dx[i] - mx);
  }
  CHECK(num / den == Approx(std::exp(-1.0 / 5.0)).margin(0.03));
  // Labelled as derived.
  std::vector<std::string> notes = DerivedNotes(a);
  REQUIRE(notes.size() == 1);
  CHECK_THAT(notes[0], Catch::Contains("sigma 4 m"));
  CHECK_THAT(notes[0], Catch::Contains("seed 99"));
  // Errors.
  Traversal none;
  none.frames.push_back(t.frames[3]);
  CHECK_THAT(AddGnssNoise(o, &none).message(), Catch::Contains("no GNSS fix"));
  o.sigma_m = -1;
  CHECK_THAT(AddGnssNoise(o, &a).message(), Catch::Contains("sigma_m"));
  o.sigma_m = 1;
  o.correlation_time_s = 0;
  CHECK_THAT(AddGnssNoise(o, &a).message(), Catch::Contains("correlation_time_s"));
  // Sizing helper: a 4.9 m median cross-pass distance -> 2.94 m per-axis sigma.
  CHECK(SigmaFromCrossPassMedian(4.9) == Approx(2.943).margin(0.001));
}

TEST_CASE("Nordland winter with noise added to its GPS, via RunImportJob", "[derived][real]") {
  if (!HaveDataset("nordland_64x32/gps_winter.csv")) return;
  TempDir dir;
  ImportJobOptions job;
  job.images.images = DatasetPath("nordland_64x32/winter.txt");
  job.images.gnss_csv = DatasetPath("nordland_64x32/gps_winter.csv");
  job.images.frame_interval_s = 10;
  job.add_noise = true;
  job.noise.sigma_m = SigmaFromCrossPassMedian(9.7);  // the Garmin Edge 500 log
  job.noise.seed = 4;
  job.output = dir.File("winter_noisy.csv");
  ImportSummary summary;
  Result<Traversal> t = RunImportJob(job, &summary);
  REQUIRE(t.ok());
  CHECK(summary.frames == 1788);
  CHECK(summary.fixes == 1417);
  CHECK(summary.derived.size() == 1);
  CHECK_THAT(summary.ToString(), Catch::Contains("1788 frames, 1417 GNSS fixes"));
  // Moved by metres, not kilometres.
  REQUIRE(t->frames[20].fix.valid());
  const double d =
      GeodesicDistanceM(t->frames[20].fix.lat_deg, t->frames[20].fix.lon_deg, 63.43698, 10.40567);
  CHECK(d > 0);
  CHECK(d < 40);
  const std::string text = ReadText(job.output);
  CHECK_THAT(text, Catch::Contains("# derived: gnss noise"));
  Result<Traversal> back = LoadTraversal(job.output);
  REQUIRE(back.ok());
  CHECK(DerivedNotes(*back).size() == 1);
  CHECK(back->frames[20].fix.lat_deg == t->frames[20].fix.lat_deg);
  // Job validation.
  ImportJobOptions bad;
  CHECK_THAT(bad.Validate().message(), Catch::Contains("exactly one"));
  bad.openmpr = "x";
  bad.traversal = "y";
  CHECK_THAT(bad.Validate().message(), Catch::Contains("2 given"));
}
