#!/usr/bin/env bash
# Installs every build and test dependency from Debian 12 packages. Nothing else is downloaded.
# clang-14 + libclang-rt-14-dev: libFuzzer for .ci/fuzz.sh. pugixml (GPX), libexiv2 (EXIF),
# gpsbabel (other GNSS log formats), gpsd + gpsd-clients + libgps (live GNSS, gpsfake in tests),
# pybind11 (Python bindings), libfaiss-dev (HNSW graphs for ungated search; it brings OpenMP),
# snakemake (the sharded-build workflow of examples/workflow and its test), locales (localedef:
# the tests that run the libraries under a comma-decimal locale compile de_DE.UTF-8).
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y \
  build-essential cmake pkg-config git \
  libopencv-dev libeigen3-dev libgeographiclib-dev libhdf5-dev hdf5-tools \
  libcli11-dev catch2 nlohmann-json3-dev libfftw3-dev libssl-dev \
  python3 python3-h5py python3-onnx python3-numpy libonnx-testdata \
  libpugixml-dev libexiv2-dev gpsbabel gpsd gpsd-clients libgps-dev \
  pybind11-dev python3-pybind11 libfaiss-dev snakemake \
  clang-14 libclang-rt-14-dev locales
