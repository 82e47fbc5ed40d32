#!/usr/bin/env bash
# Installs every Debian (bookworm) package SpaceVLA's build, demo and tests need, when missing.
# As root it runs apt-get; otherwise it prints the exact apt line to run and stops.
set -euo pipefail

PACKAGES=(
  cmake g++ make pkg-config git
  libeigen3-dev libembree-dev libassimp-dev libopencv-dev
  libprotobuf-dev protobuf-compiler libgrpc++-dev protobuf-compiler-grpc
  libsqlite3-dev libgtest-dev libgmock-dev
  libopenxr-dev libopenxr-loader1          # the XR client and its simulated-headset runtime
  openxr-layer-corevalidation libopenxr-utils   # the tests run the app under Khronos core validation
  libtorch-dev                             # tinyvla, the learned policy (libtorch 1.13, CPU)
  libmujoco-dev libqhull-dev                # MuJoCo's CMake target names /usr/include/libqhull_r
  libegl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri libosmesa6-dev   # headless GL through Mesa
  libx11-dev libglx-mesa0 libpng-dev xvfb    # the XR client's OpenGL session: GLX binding (tested under Xvfb), headset PNGs
  python3 python3-grpcio python3-protobuf   # the example remote client
  libcli11-dev nlohmann-json3-dev           # command lines, JSON (benchmarks, asset manifest)
  openssl                                   # the TLS test makes a self-signed certificate
  libcurl4-openssl-dev libssl-dev           # policy: the openvla-rest HTTP client, base64 (libcrypto)
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} Debian packages present"
  exit 0
fi

echo "setup: missing Debian packages: ${missing[*]}"
if [ "$(id -u)" -ne 0 ]; then
  echo "setup: not root; run this and try again:" >&2
  echo "  sudo apt-get update && sudo apt-get install -y --no-install-recommends ${missing[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "setup: installed ${#missing[@]} packages"
