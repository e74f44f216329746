#include "mpr/match/build/map_builder.h"

#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>

#include <catch2/catch.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/test_support.h"
#include "map/reader/map_test_util.h"
#include "mpr/map/core/file_util.h"
#include "mpr/map/import/import.h"
#include "mpr/map/reader/map_reader.h"
#include "mpr/map/writer/map_writer.h"
#include "mpr/match/descriptors/vocabulary.h"

namespace fs = std::filesystem;

namespace mpr::match {
namespace {

// A manifest of the first `n` frames of a Gardens Point traversal, with real GNSS-free frames.
std::string GardensManifest(const test::TempDir& dir, const std::string& traversal, int n,
                            const std::string& name) {
  auto t = map::LoadTraversal(test::DatasetPath("gardens_point/" + traversal + ".txt"));
  REQUIRE(t.ok());
  t->frames.resize(n);
  const std::string path = dir.File(name);
  REQUIRE(map::WriteManifest(*t, path).ok());
  return path;
}

BuildOptions SmallOptions(const std::string& traversal) {
  BuildOptions o;
  o.traversals = {traversal};
  o.channels = {"gist/color", "ldb/color", "bow/color"};
  o.vocabulary.branching = 4;
  o.vocabulary.depth = 3;
  o.threads = 1;
  return o;
}

// The same channels, row for row, over the same vocabulary.
void RequireSameChannels(const map::RouteMap& a, const map::RouteMap& b) {
  REQUIRE(a.channels.size() == b.channels.size());
  for (size_t c = 0; c < a.channels.size(); ++c) {
    test::RequireChannelsEqual(a.channels[c], b.channels[c]);
  }
  CHECK(a.vocabulary.fingerprint == b.vocabulary.fingerprint);
}

TEST_CASE("mapbuild on real Gardens Point images writes a valid map", "[build]") {
  if (!test::HaveDataset("gardens_point/day_left.txt")) return;
  test::TempDir dir;
  BuildOptions o = SmallOptions(GardensManifest(dir, "day_left", 12, "db.csv"));
  o.output = dir.File("map.h5");
  auto summary = BuildMap(o);
  REQUIRE(summary.ok());
  CHECK(summary->frames == 12);
  CHECK(summary->skipped == 0);
  CHECK(summary->vocabulary_trained);
  CHECK(summary->file_bytes == static_cast<int64_t>(fs::file_size(o.output)));
  REQUIRE(map::ValidateMapFile(o.output).ok());
  auto m = map::ReadRouteMap(o.output);
  REQUIRE(m.ok());
  CHECK(m->frames.size() == 12);
  CHECK(m->segments.size() == 1);
  CHECK(m->channels.size() == 3);
  CHECK(m->FindChannel("gist/color")->dimension == 1152);
  CHECK(m->FindChannel("ldb/color")->dimension == 522);
  CHECK(m->FindChannel("bow/color")->dimension == m->vocabulary.num_words());
  CHECK(m->matcher.weights.at("gist/color") == Approx(1.579));
  CHECK(m->provenance.size() == 1);
  CHECK(m->provenance[0].tool == "mapbuild");
  CHECK_FALSE(m->provenance[0].inputs.empty());
  // Only the final file is left in the directory.
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) files += e.is_regular_file();
  CHECK(files == 2);  // db.csv + map.h5
}

TEST_CASE("traversals of one name become segments of distinct names", "[build]") {
  if (!test::HaveDataset("gardens_point/day_left.txt")) return;
  test::TempDir dir;
  // Two manifests of one file name in two folders (a manifest is named by its file's stem).
  fs::create_directories(dir.File("x"));
  fs::create_directories(dir.File("y"));
  const std::string a = GardensManifest(dir, "day_left", 4, "x/day_left.csv");
  const std::string b = GardensManifest(dir, "day_right", 4, "y/day_left.csv");
  BuildOptions o = SmallOptions(a);
  o.traversals = {a, b, a};
  o.channels = {"gist/color"};
  o.output = dir.File("map.h5");
  REQUIRE(BuildMap(o).ok());
  auto m = map::ReadRouteMap(o.output);
  REQUIRE(m.ok());
  REQUIRE(m->segments.size() == 3);
  CHECK(m->segments[0].name == "day_left");
  CHECK(m->segments[1].name == "day_left_2");
  CHECK(m->segments[2].name == "day_left_3");
  CHECK(m->frames[4].id.rfind("day_left_2/", 0) == 0);
}

TEST_CASE("mapbuild output does not depend on the thread count", "[build]") {
  if (!test::HaveDataset("gardens_point/day_left.txt")) return;
  test::TempDir dir;
  BuildOptions o = SmallOptions(GardensManifest(dir, "day_left", 10, "db.csv"));
  BuildSummary s1, s2;
  auto one = BuildRouteMap(o, &s1);
  o.threads = 2;
  auto two = BuildRouteMap(o, &s2);
  REQUIRE(one.ok());
  REQUIRE(two.ok());
  RequireSameChannels(*one, *two);
}

TEST_CASE("mapbuild stops on a corrupt image, or skips it with skip_bad_frames", "[build]") {
  if (!test::HaveDataset("gardens_point/day_left.txt")) return;
  test::TempDir dir;
  auto t = map::LoadTraversal(test::DatasetPath("gardens_point/day_left.txt"));
  REQUIRE(t.ok());
  t->frames.resize(6);
  // Frame 3's image becomes a truncated JPEG: the header parses, decoding fails.
  std::ifstream in(t->frames[3].color_path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  bytes.resize(300);
  const std::string bad = dir.File("corrupt.jpg");
  std::ofstream(bad, std::ios::binary) << bytes;
  t->frames[3].color_path = bad;
  REQUIRE(map::WriteManifest(*t, dir.File("db.csv")).ok());

  BuildOptions o = SmallOptions(dir.File("db.csv"));
  o.channels = {"gist/color", "ldb/color"};
  o.check_images = false;  // let the builder meet the bad frame
  o.output = dir.File("map.h5");
  auto failed = BuildMap(o);
  REQUIRE_FALSE(failed.ok());
  CHECK_THAT(failed.status().message(), Catch::Contains("corrupt.jpg"));
  CHECK_THAT(failed.status().message(), Catch::Contains(t->frames[3].id));
  CHECK_FALSE(fs::exists(o.output));

  o.skip_bad_frames = true;
  auto skipped = BuildMap(o);
  REQUIRE(skipped.ok());
  CHECK(skipped->frames == 5);
  CHECK(skipped->skipped == 1);
  auto m = map::ReadRouteMap(o.output);
  REQUIRE(m.ok());
  REQUIRE(m->provenance[0].skipped_frames.size() == 1);
  CHECK_THAT(m->provenance[0].skipped_frames[0], Catch::Contains("corrupt.jpg"));
  for (const auto& f : m->frames) CHECK(f.id != t->frames[3].id);

  // With a BoW channel the skipped frame is no image of the vocabulary either: its words'
  // inverse document frequencies are those of a build of the good frames alone.
  o.channels = {"bow/color"};
  o.output = dir.File("bow_skipped.h5");
  REQUIRE(BuildMap(o).ok());
  map::Traversal good = *t;
  good.frames.erase(good.frames.begin() + 3);
  REQUIRE(map::WriteManifest(good, dir.File("good.csv")).ok());
  BuildOptions g = o;
  g.traversals = {dir.File("good.csv")};
  g.skip_bad_frames = false;
  g.output = dir.File("bow_good.h5");
  REQUIRE(BuildMap(g).ok());
  auto a = map::ReadRouteMap(o.output), b = map::ReadRouteMap(g.output);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  CHECK(a->vocabulary.fingerprint == b->vocabulary.fingerprint);
  CHECK(a->vocabulary.params["num_images"] == 5);
  CHECK(b->vocabulary.params["num_images"] == 5);
  RequireSameChannels(*a, *b);
}

TEST_CASE("mapbuild refuses to write its map over one of its images", "[build]") {
  if (!test::HaveDataset("gardens_point/day_left.txt")) return;
  test::TempDir dir;
  auto t = map::LoadTraversal(test::DatasetPath("gardens_point/day_left.txt"));
  REQUIRE(t.ok());
  t->frames.resize(4);
  const std::string copy = dir.File("Image002.jpg");
  fs::copy_file(t->frames[2].color_path, copy);
  t->frames[2].color_path = copy;
  REQUIRE(map::WriteManifest(*t, dir.File("db.csv")).ok());
  const auto before = map::Sha256File(copy);
  REQUIRE(before.ok());
  BuildOptions o = SmallOptions(dir.File("db.csv"));
  o.channels = {"gist/color"};
  o.output = copy;
  auto r = BuildMap(o);
  REQUIRE_FALSE(r.ok());
  CHECK_THAT(r.status().message(),
             Catch::Contains("is an image of traversal") && Catch::Contains("frame 2"));
  CHECK(*map::Sha256File(copy) == *before);
}

TEST_CASE("a vocabulary trained by mapvocab is reused by mapbuild", "[build]") {
  if (!test::HaveDataset("gardens_point/day_left.txt")) return;
  test::TempDir dir;
  VocabularyBuildOptions vo;
  vo.traversals = {GardensManifest(dir, "day_left", 8, "a.csv"),
                   GardensManifest(dir, "day_right", 8, "b.csv")};
  vo.vocabulary.branching = 4;
  vo.vocabulary.depth = 3;
  auto v = TrainVocabularyFromTraversals(vo);
  REQUIRE(v.ok());
  CHECK(v->fingerprint == VocabularyFingerprint(*v));
  REQUIRE(map::WriteVocabularyFile(*v, dir.File("vocab.h5")).ok());

  BuildOptions o = SmallOptions(vo.traversals[0]);
  o.channels = {"bow/color"};
  o.vocabulary_path = dir.File("vocab.h5");
  BuildSummary s;
  auto m = BuildRouteMap(o, &s);
  REQUIRE(m.ok());
  CHECK_FALSE(s.vocabulary_trained);
  CHECK(m->vocabulary.fingerprint == v->fingerprint);
  CHECK(m->FindChannel("bow/color")->params.at("vocabulary_fingerprint") == v->fingerprint);
}

TEST_CASE("shards of a build together hold the frames and data of one build", "[build]") {
  if (!test::HaveDataset("gardens_point/day_left.txt")) return;
  test::TempDir dir;
  BuildOptions o = SmallOptions(GardensManifest(dir, "day_left", 9, "db.csv"));
  o.channels = {"gist/color", "ldb/color"};
  auto whole = BuildRouteMap(o, nullptr);
  REQUIRE(whole.ok());
  o.shard_count = 2;
  std::vector<float> gist;
  std::vector<std::string> ids;
  for (int k = 0; k < 2; ++k) {
    o.shard_index = k;
    auto part = BuildRouteMap(o, nullptr);
    REQUIRE(part.ok());
    const auto& shard = part->provenance[0].config.at("shard");
    CHECK(shard.at("count") == 2);
    CHECK(shard.at("index") == k);
    const auto& g = part->FindChannel("gist/color")->f32;
    gist.insert(gist.end(), g.begin(), g.end());
    for (const auto& f : part->frames) ids.push_back(f.id);
  }
  CHECK(gist == whole->FindChannel("gist/color")->f32);
  REQUIRE(ids.size() == whole->frames.size());
  for (size_t i = 0; i < ids.size(); ++i) CHECK(ids[i] == whole->frames[i].id);
  // BoW shards without a shared vocabulary are refused.
  o.channels = {"bow/color"};
  auto refused = BuildRouteMap(o, nullptr);
  REQUIRE_FALSE(refused.ok());
  CHECK_THAT(refused.status().message(), Catch::Contains("vocabulary"));
}

TEST_CASE("depth and infrared channels from an RGB-D traversal", "[build]") {
  if (!test::HaveDataset("sevenscenes_stairs_mini/frames_poses.csv")) return;
  test::TempDir dir;
  // Real 7-Scenes color + 16-bit depth; infrared is DERIVED here (grey of the color image),
  // because no dataset here has infrared: it only exercises the infrared code path.
  std::ofstream color(dir.File("color.txt")), depth(dir.File("depth.txt")), ir(dir.File("ir.txt"));
  int k = 0;
  for (const char* seq : {"seq-01", "seq-02", "seq-03", "seq-04"}) {
    for (int f = 0; f < 3; ++f, ++k) {
      const std::string base = test::DatasetPath(std::string("sevenscenes_stairs_mini/") + seq +
                                                 "/frame-00000" + std::to_string(f));
      color << base << ".color.jpg\n";
      depth << base << ".depth.png\n";
      cv::Mat grey = cv::imread(base + ".color.jpg", cv::IMREAD_GRAYSCALE);
      REQUIRE_FALSE(grey.empty());
      const std::string irp = dir.File("ir" + std::to_string(k) + ".png");
      REQUIRE(cv::imwrite(irp, grey));
      ir << irp << "\n";
    }
  }
  color.close();
  depth.close();
  ir.close();
  map::ImageImportOptions io;
  io.images = dir.File("color.txt");
  io.depth = dir.File("depth.txt");
  io.infrared = dir.File("ir.txt");
  auto t = map::ImportImages(io);
  REQUIRE(t.ok());
  REQUIRE(map::WriteManifest(*t, dir.File("rgbd.csv")).ok());
  BuildOptions o;
  o.traversals = {dir.File("rgbd.csv")};
  o.vocabulary.branching = 4;
  o.vocabulary.depth = 2;
  o.output = dir.File("map.h5");
  auto s = BuildMap(o);
  REQUIRE(s.ok());
  CHECK(s->channels == DefaultChannels(true, true, false));
  CHECK(s->channels.size() == 8);
  auto m = map::ReadRouteMap(o.output);
  REQUIRE(m.ok());
  CHECK(m->frames.size() == 12);
  CHECK(m->FindChannel("gist/depth")->dimension == 384);
  CHECK(m->FindChannel("ldb/infrared") != nullptr);
  CHECK(m->FindChannel("bow/infrared") != nullptr);
}

TEST_CASE("mapbuild from a generated OpenMPR-layout folder with depth and infrared", "[build]") {
  if (!test::HaveDataset("sevenscenes_stairs_mini/frames_poses.csv")) return;
  test::TempDir dir;
  // <prefix>color.png / depth.png / rightIR.png and a tab-separated of.txt with NMEA
  // ddmm.mmmm positions. Color and 16-bit depth are real 7-Scenes frames; infrared is DERIVED
  // (grey of the color image) and the positions are made up along a line near Hangzhou, as
  // the paper's data was recorded there: only the layout and the build path are tested.
  std::ofstream of(dir.File("of.txt"));
  int k = 0;
  for (const char* seq : {"seq-01", "seq-02", "seq-03", "seq-04"}) {
    for (int f = 0; f < 3; ++f, ++k) {
      const std::string base = test::DatasetPath(std::string("sevenscenes_stairs_mini/") + seq +
                                                 "/frame-00000" + std::to_string(f));
      cv::Mat color = cv::imread(base + ".color.jpg", cv::IMREAD_COLOR);
      cv::Mat depth = cv::imread(base + ".depth.png", cv::IMREAD_UNCHANGED);
      REQUIRE(depth.type() == CV_16UC1);
      cv::Mat grey;
      cv::cvtColor(color, grey, cv::COLOR_BGR2GRAY);
      const std::string prefix = dir.File(std::to_string(k + 1));
      REQUIRE(cv::imwrite(prefix + "color.png", color));
      REQUIRE(cv::imwrite(prefix + "depth.png", depth));
      REQUIRE(cv::imwrite(prefix + "rightIR.png", grey));
      // 30 deg 15.9000 N, 120 deg 7.2000 E, moving ~2 m north per frame.
      of << k + 1 << "\t" << std::fixed << std::setprecision(6) << 3015.9 + 0.001 * k << "\t"
         << 12007.2 << "\t0\t0\t" << (k % 5 == 0 ? 1 : 0) << "\n";
    }
  }
  of.close();
  BuildOptions o;
  o.traversals = {dir.path()};
  o.vocabulary.branching = 4;
  o.vocabulary.depth = 2;
  o.output = dir.File("map.h5");
  auto s = BuildMap(o);
  REQUIRE(s.ok());
  CHECK(s->channels.size() == 8);
  auto m = map::ReadRouteMap(o.output);
  REQUIRE(m.ok());
  REQUIRE(m->frames.size() == 12);
  CHECK(m->utm_zone == 51);
  CHECK(m->frames[0].fix.lat_deg == Approx(30.265).epsilon(1e-9));
  CHECK(m->frames[0].fix.lon_deg == Approx(120.12).epsilon(1e-9));
  CHECK(m->frames[11].northing_m - m->frames[0].northing_m == Approx(11 * 1.853).epsilon(0.01));
  CHECK(m->grid.frame_index.size() == 12);
  CHECK_THAT(m->frames[0].depth_source, Catch::EndsWith("1depth.png"));
  CHECK_THAT(m->frames[11].infrared_source, Catch::EndsWith("12rightIR.png"));
  CHECK(m->FindChannel("gist/depth") != nullptr);
  CHECK(m->FindChannel("bow/infrared") != nullptr);
}

TEST_CASE("BuildOptions::Validate names the bad field", "[build]") {
  BuildOptions o;
  CHECK_THAT(o.Validate().message(), Catch::Contains("traversals"));
  o.traversals = {"x.csv"};
  CHECK(o.Validate().ok());
  o.image_width = 4;
  CHECK_THAT(o.Validate().message(), Catch::Contains("image_width"));
  o.image_width = 320;
  o.shard_count = 3;
  o.shard_index = 3;
  CHECK_THAT(o.Validate().message(), Catch::Contains("shard_index"));
  o.shard_index = 0;
  o.channels = {"bow/depth"};
  CHECK_FALSE(o.Validate().ok());
  o.channels = {"gist/color"};
  o.matcher.v_max = 0.1;
  CHECK_THAT(o.Validate().message(), Catch::Contains("v_max"));
  // What the finished map's own check would refuse is refused before any work.
  o.matcher.v_max = std::numeric_limits<double>::infinity();
  CHECK_THAT(o.Validate().message(), Catch::Contains("v_max"));
  o.matcher.v_max = 2.5;
  o.matcher.n_q = map::kMaxWindowQueries + 1;
  CHECK_THAT(o.Validate().message(), Catch::Contains("matcher.n_q: 1001 is outside [1, 1000]"));
  o.matcher.n_q = 10;
  o.matcher.gnss_radius_m = std::numeric_limits<double>::infinity();
  CHECK_THAT(o.Validate().message(), Catch::Contains("gnss_radius_m"));
  o.matcher.gnss_radius_m = 15;
  o.threads = kMaxBuildThreads + 1;
  CHECK_THAT(o.Validate().message(), Catch::Contains("threads: 257 is outside [0, 256]"));
  o.threads = kMaxBuildThreads;
  CHECK(o.Validate().ok());
  // Paths the map records must be UTF-8 (refused up front, not when the map is written).
  o.traversals = {"lat/caf\xe9.csv"};
  CHECK_THAT(o.Validate().message(),
             Catch::Contains("traversals[0]") && Catch::Contains("not UTF-8 text"));
  o.traversals = {"x.csv"};
  o.vocabulary_path = "v\xff.h5";
  CHECK_THAT(o.Validate().message(), Catch::Contains("vocabulary_path: the path is not UTF-8"));
}

}  // namespace
}  // namespace mpr::match
