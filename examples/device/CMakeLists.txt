# A device application embedding the online matcher: a standalone CMake project that uses an
# installed mpr (find_package(mpr)) and links only the on-device matcher target.
#   cmake -S examples/device -B build-device -DCMAKE_PREFIX_PATH=<mpr install prefix>
#   cmake --build build-device && build-device/device_match MAP.h5 VIDEO|CAMERA_INDEX [EVERY_S]
cmake_minimum_required(VERSION 3.22)
project(mpr_device_example LANGUAGES C CXX)
find_package(mpr 0.1 REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core videoio)  # the video / camera input
add_executable(device_match device_match.cc)
target_compile_features(device_match PRIVATE cxx_std_17)
target_link_libraries(device_match PRIVATE mpr::match_matcher opencv_videoio)
