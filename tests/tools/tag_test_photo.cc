// Test helper (not installed): copies a real image and writes DERIVED EXIF capture-time tags
// into the copy (libexiv2), for the photo-import tool tests: DateTimeOriginal (the camera's
// clock), optionally OffsetTimeOriginal and a GPS date/time stamp.
#include <exception>
#include <filesystem>
#include <iostream>
#include <string>

#include <CLI/CLI.hpp>
#include <exiv2/exiv2.hpp>

int main(int argc, char** argv) {
  CLI::App app{"Copy SRC to DST and write EXIF capture-time tags into DST."};
  std::string src, dst, original, offset, gps;
  app.add_option("src", src, "Source image (JPEG)")->required()->check(CLI::ExistingFile);
  app.add_option("dst", dst, "Tagged copy")->required();
  app.add_option("--original", original, "DateTimeOriginal, \"YYYY:MM:DD HH:MM:SS\"");
  app.add_option("--offset", offset, "OffsetTimeOriginal, \"+HH:MM\"");
  app.add_option("--gps-utc", gps, "GPS date and time stamp, \"YYYY:MM:DD HH:MM:SS\" (UTC)");
  CLI11_PARSE(app, argc, argv);
  try {
    std::filesystem::copy_file(src, dst, std::filesystem::copy_options::overwrite_existing);
    Exiv2::Image::AutoPtr img = Exiv2::ImageFactory::open(dst);
    img->readMetadata();
    Exiv2::ExifData& d = img->exifData();
    if (!original.empty()) d["Exif.Photo.DateTimeOriginal"] = original;
    if (!offset.empty()) d["Exif.Photo.OffsetTimeOriginal"] = offset;
    if (gps.size() == 19) {
      d["Exif.GPSInfo.GPSDateStamp"] = gps.substr(0, 10);
      d["Exif.GPSInfo.GPSTimeStamp"] =
          gps.substr(11, 2) + "/1 " + gps.substr(14, 2) + "/1 " + gps.substr(17, 2) + "/1";
    } else if (!gps.empty()) {
      std::cerr << "--gps-utc: expected YYYY:MM:DD HH:MM:SS, got " << gps << "\n";
      return 2;
    }
    img->setExifData(d);
    img->writeMetadata();
  } catch (const std::exception& e) {
    std::cerr << dst << ": " << e.what() << "\n";
    return 1;
  }
  return 0;
}
