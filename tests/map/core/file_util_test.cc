#include "mpr/map/core/file_util.h"

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>

#include <catch2/catch.hpp>

#include "common/test_support.h"

namespace fs = std::filesystem;

namespace mpr::map {
namespace {

size_t CountFiles(const std::string& dir) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.is_regular_file() ? 1 : 0;
  return n;
}

TEST_CASE("AtomicOutput leaves nothing without Commit", "[file_util]") {
  test::TempDir dir;
  const std::string target = dir.File("out.bin");
  {
    AtomicOutput out(target);
    CHECK(fs::path(out.temp_path()).parent_path() == fs::path(target).parent_path());
    std::FILE* f = std::fopen(out.temp_path().c_str(), "wb");
    REQUIRE(f);
    std::fputs("partial", f);
    std::fclose(f);
    CHECK_FALSE(fs::exists(target));
  }
  CHECK_FALSE(fs::exists(target));
  CHECK(CountFiles(dir.path()) == 0);
}

TEST_CASE("an output name near the 255-byte limit is written atomically too", "[file_util]") {
  // Its temporary name ("." + name + ".tmp-PID-N") would pass the limit: the copy of the name
  // in it is shortened, and the file lands under its own name.
  test::TempDir dir;
  for (size_t len : {200u, 240u, 255u}) {
    const std::string target = dir.File(std::string(len - 3, 'm') + ".h5");
    AtomicOutput probe(target);
    CHECK(fs::path(probe.temp_path()).filename().string().size() <= 255);
    REQUIRE(WriteFileAtomically(target, "content").ok());
    auto back = ReadFileToString(target);
    REQUIRE(back.ok());
    CHECK(*back == "content");
  }
  CHECK(CountFiles(dir.path()) == 3);
}

TEST_CASE("WriteFileAtomically replaces the file in one step", "[file_util]") {
  test::TempDir dir;
  const std::string target = dir.File("a.txt");
  REQUIRE(WriteFileAtomically(target, "first").ok());
  REQUIRE(WriteFileAtomically(target, "second").ok());
  auto back = ReadFileToString(target);
  REQUIRE(back.ok());
  CHECK(*back == "second");
  CHECK(CountFiles(dir.path()) == 1);
  Status s = WriteFileAtomically(dir.File("missing/dir/x"), "x");
  CHECK_FALSE(s.ok());
  CHECK_THAT(s.message(), Catch::Contains("missing/dir"));
}

TEST_CASE("WriteFileAtomically keeps the replaced file's mode, and replaces a link, not its target",
          "[file_util]") {
  test::TempDir dir;
  const std::string target = dir.File("v3.h5");
  REQUIRE(WriteFileAtomically(target, "old").ok());
  REQUIRE(chmod(target.c_str(), 0640) == 0);
  REQUIRE(WriteFileAtomically(target, "new").ok());
  struct stat st;
  REQUIRE(stat(target.c_str(), &st) == 0);
  CHECK((st.st_mode & 07777) == 0640);
  // current.h5 -> v3.h5: the name given gets the new file (its signature, current.h5.sig, is
  // the one checked against it), v3.h5 keeps what it held.
  const std::string link = dir.File("current.h5");
  fs::create_symlink("v3.h5", link);
  REQUIRE(WriteFileAtomically(link, "newer").ok());
  CHECK_FALSE(fs::is_symlink(link));
  CHECK(*ReadFileToString(link) == "newer");
  CHECK(*ReadFileToString(target) == "new");
  for (const auto& e : fs::directory_iterator(dir.path())) {
    CHECK(e.path().filename().string().rfind(".", 0) != 0);  // No temporary file left.
  }
}

TEST_CASE("the cleanup handlers leave a signal the process ignores ignored (nohup)",
          "[file_util]") {
  // In a child process: the handlers are installed once per process.
  const pid_t child = fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    std::signal(SIGHUP, SIG_IGN);  // As nohup starts a program.
    InstallCleanupSignalHandlers();
    struct sigaction hup {
    }, term{};
    sigaction(SIGHUP, nullptr, &hup);
    sigaction(SIGTERM, nullptr, &term);
    _exit(hup.sa_handler == SIG_IGN && term.sa_handler != SIG_DFL && term.sa_handler != SIG_IGN
              ? 0
              : 1);
  }
  int status = 0;
  REQUIRE(waitpid(child, &status, 0) == child);
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
}

TEST_CASE("WriteFileAtomically never replaces a device, pipe or folder", "[file_util]") {
  // Renaming onto /dev/null as root would turn it into a regular file; a FIFO shows the same
  // without privileges.
  test::TempDir dir;
  const std::string fifo = dir.File("pipe");
  REQUIRE(mkfifo(fifo.c_str(), 0600) == 0);
  Status s = WriteFileAtomically(fifo, "x");
  CHECK_FALSE(s.ok());
  CHECK_THAT(s.message(), Catch::Contains("pipe") && Catch::Contains("not a regular file"));
  CHECK(fs::is_fifo(fifo));
  CHECK(CountFiles(dir.path()) == 0);  // The temporary file is gone too.
  fs::create_directory(dir.File("folder"));
  CHECK_FALSE(WriteFileAtomically(dir.File("folder"), "x").ok());
  CHECK(fs::is_directory(dir.File("folder")));
}

TEST_CASE("AtomicOutputBatch: all files or none, earlier files kept", "[file_util]") {
  test::TempDir dir;
  const std::string a = dir.File("a.txt"), b = dir.File("b.txt");
  REQUIRE(WriteFileAtomically(a, "old a").ok());
  {
    AtomicOutputBatch batch;
    REQUIRE(batch.Write(a, "new a", 5).ok());
    REQUIRE(batch.Write(b, "new b", 5).ok());
    CHECK(batch.size() == 2);
    CHECK(*ReadFileToString(a) == "old a");
    CHECK_FALSE(fs::exists(b));
  }  // destroyed without Commit
  CHECK(*ReadFileToString(a) == "old a");
  CHECK(CountFiles(dir.path()) == 1);

  AtomicOutputBatch batch;
  REQUIRE(batch.Write(a, "new a", 5).ok());
  REQUIRE(batch.Write(b, "new b", 5).ok());
  REQUIRE(batch.Commit().ok());
  CHECK(*ReadFileToString(a) == "new a");
  CHECK(*ReadFileToString(b) == "new b");
  CHECK(CountFiles(dir.path()) == 2);
  CHECK_FALSE(batch.Commit().ok());  // at most once
  CHECK_FALSE(batch.Write(a, "x", 1).ok());

  // A folder among the final paths is refused before anything is renamed.
  fs::create_directory(dir.File("c"));
  AtomicOutputBatch refused;
  REQUIRE(refused.Write(a, "third", 5).ok());
  REQUIRE(refused.Write(dir.File("c"), "x", 1).ok());
  Status s = refused.Commit();
  CHECK_THAT(s.message(), Catch::Contains("/c: it exists and is not a regular file"));
  CHECK(*ReadFileToString(a) == "new a");

  Status missing = AtomicOutputBatch().Write(dir.File("missing/x"), "x", 1);
  CHECK_THAT(missing.message(), Catch::Contains("cannot write") && Catch::Contains("missing/x"));
}

TEST_CASE("SHA-256 of known vectors", "[file_util]") {
  CHECK(Sha256Hex("abc", 3) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  test::TempDir dir;
  REQUIRE(WriteFileAtomically(dir.File("abc"), "abc").ok());
  auto h = Sha256File(dir.File("abc"));
  REQUIRE(h.ok());
  CHECK(*h == Sha256Hex("abc", 3));
  CHECK_FALSE(Sha256File(dir.File("nope")).ok());
  CHECK_THAT(Sha256File(dir.File("nope")).status().message(), Catch::Contains("nope"));
}

TEST_CASE("SameFile detects aliases", "[file_util]") {
  test::TempDir dir;
  REQUIRE(WriteFileAtomically(dir.File("m.h5"), "x").ok());
  CHECK(SameFile(dir.File("m.h5"), dir.path() + "/./m.h5"));
  CHECK_FALSE(SameFile(dir.File("m.h5"), dir.File("n.h5")));
}

}  // namespace
}  // namespace mpr::map
