#include "mpr/map/core/status.h"

#include <catch2/catch.hpp>

namespace mpr::map {
namespace {

Result<int> Half(int x) {
  if (x % 2) return Status::InvalidArgument("x: odd value " + std::to_string(x));
  return x / 2;
}

Status Quarter(int x, int* out) {
  MPR_ASSIGN_OR_RETURN(int h, Half(x));
  MPR_ASSIGN_OR_RETURN(int q, Half(h));
  *out = q;
  return Status::Ok();
}

TEST_CASE("Status carries code and message", "[status]") {
  Status ok;
  CHECK(ok.ok());
  CHECK(ok.ToString() == "ok");
  Status bad = Status::NotFound("map.h5: no such file");
  CHECK_FALSE(bad.ok());
  CHECK(bad.code() == StatusCode::kNotFound);
  CHECK(bad.ToString() == "not found: map.h5: no such file");
  CHECK(bad.WithContext("loading").message() == "loading: map.h5: no such file");
  CHECK(ok.WithContext("x").ok());
}

TEST_CASE("Result and the propagation macros", "[status]") {
  int q = 0;
  CHECK(Quarter(8, &q).ok());
  CHECK(q == 2);
  Status s = Quarter(6, &q);
  CHECK(s.code() == StatusCode::kInvalidArgument);
  CHECK(s.message() == "x: odd value 3");
  Result<int> from_ok_status{Status::Ok()};
  CHECK_FALSE(from_ok_status.ok());
  CHECK(from_ok_status.status().code() == StatusCode::kInternal);
}

}  // namespace
}  // namespace mpr::map
