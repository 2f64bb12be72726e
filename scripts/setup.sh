#!/usr/bin/env bash
# Installs every Debian 12 package the project builds, tests and runs with. Idempotent.
set -euo pipefail
packages=(
  build-essential cmake ninja-build clang pkg-config dpkg-dev file
  libgtest-dev libgmock-dev libbenchmark-dev
  flatbuffers-compiler libflatbuffers-dev
  libeigen3-dev nlohmann-json3-dev libcli11-dev
  libhdf5-dev
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  cyclonedds-dev cyclonedds-tools
  libmujoco-dev libosmesa6-dev
  libcurl4-openssl-dev
  python3-torch python3-onnx python3-numpy python3-h5py
  crossbuild-essential-arm64 qemu-user-static
)
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${packages[@]}"
