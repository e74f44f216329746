# A consumer project: checks that an installed mpr is found with find_package(mpr) and that
# mpr::map and mpr::match link. Configured and built by tests/tools/package_test.sh.
cmake_minimum_required(VERSION 3.22)
project(mpr_consumer LANGUAGES C CXX)
find_package(mpr 0.1 REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE mpr::map mpr::match)
