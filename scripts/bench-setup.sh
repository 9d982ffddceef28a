#!/usr/bin/env bash
# Installs the benchmark's peers and its plotting tool from Debian's packages, skipping what is
# already there. Idempotent, like scripts/setup.sh. Never needed by the tests: scripts/bench.sh
# runs it, and every peer is optional there (a missing one is reported, not fatal).
#   libvips-tools      vips gaussblur / composite2 / perlin
#   openimageio-tools  oiiotool --over / --colorconvert / --resize
#   gegl               gegl -x graph (gaussian-blur, perlin-noise, over)
#   opencolorio-tools  ocioconvert (the OCIO oracle)
#   gnuplot-nox        the Pareto plot (PNG)
set -uo pipefail

packages=(libvips-tools openimageio-tools gegl opencolorio-tools gnuplot-nox)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "bench-setup: all ${#packages[@]} packages present"
  exit 0
fi

sudo=""
if [ "$(id -u)" -ne 0 ]; then
  if ! command -v sudo >/dev/null 2>&1; then
    echo "bench-setup: need root (or sudo) to install: ${missing[*]}; the benchmark skips what is missing" >&2
    exit 1
  fi
  sudo="sudo"
fi
echo "bench-setup: installing ${missing[*]}"
$sudo apt-get update -qq || echo "bench-setup: apt-get update failed; trying the install anyway" >&2
# One package at a time, so one that cannot be had does not keep the others out.
status=0
for p in "${missing[@]}"; do
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "$p" >/dev/null \
    || { echo "bench-setup: could not install $p" >&2; status=1; }
done
exit $status
