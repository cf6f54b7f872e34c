#!/usr/bin/env bash
# Installs everything lapose needs to build, test and run, from Debian 12's
# own packages (run as root on a fresh machine).
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
pkgs=(build-essential cmake pkg-config
      libopencv-dev libeigen3-dev libcli11-dev nlohmann-json3-dev
      libgtest-dev libgmock-dev libbenchmark-dev ffmpeg libopenigtlink-dev libqhull-dev
      # the report test renders the HTML in a real browser
      chromium
      # detector training and its CI smoke run (Debian's PyTorch, no pip);
      # OpenBLAS: PyTorch on Debian falls back to reference BLAS without it
      python3-torch python3-onnx python3-opencv python3-numpy libopenblas0-pthread)
missing=()
for p in "${pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps: installing ${missing[*]}"
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "install-deps: all dependencies present"
fi
