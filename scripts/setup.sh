#!/usr/bin/env bash
# Installs the Debian packages Gouache needs, skipping what is already there. Idempotent.
# Debian 12 (bookworm); run as root (or with sudo available).
#   bash scripts/setup.sh [--tests]
set -euo pipefail

packages=(
  cmake g++ ninja-build pkg-config python3                     # python3: bench scripts and the headline check
  libegl-dev libegl-mesa0 libgl1-mesa-dri libepoxy-dev          # headless EGL + OpenGL (llvmpipe on CPUs)
  libopenimageio-dev openimageio-tools libopenexr-dev libimath-dev libtiff-dev libdeflate-dev libpng-dev libjpeg-dev
  libopencolorio-dev libglm-dev nlohmann-json3-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  clang libclang-rt-14-dev llvm clang-format                     # the sanitizer build and libFuzzer (scripts/test.sh, fuzz.sh); the format check
)

# --tests: also what only the test suite needs (Slurm and munge for tests/slurm's integration test).
if [ "${1:-}" = --tests ]; then
  packages+=(slurmctld slurmd slurm-client munge graphviz)  # graphviz: the plan --dot test draws its picture
  packages+=(pybind11-dev python3-dev python3-numpy python3-pytest python3-openimageio)  # the Python module and its pytest suite
  packages+=(chromium)  # the render --report test loads the page in a headless browser
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi

sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null 2>&1 || { echo "setup: need root (or sudo) to install: ${missing[*]}" >&2; exit 1; }
  sudo="sudo"
fi
echo "setup: installing ${missing[*]}"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
