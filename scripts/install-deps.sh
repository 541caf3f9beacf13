#!/usr/bin/env bash
# Installs every Debian 12 package calib needs to build, test and run.
# Idempotent: skips apt entirely when everything is already present.
# Used by the README quick start, .ci/run and docker/Dockerfile, so this is the one list.
#
#   scripts/install-deps.sh            # build + test + runtime packages
#   scripts/install-deps.sh --build    # the same without the browser (the image's build stage)
#   scripts/install-deps.sh --runtime  # only what the calibd/calibctl binaries need at run time
#   scripts/install-deps.sh --fuzz     # clang and libFuzzer for scripts/fuzz.sh
set -euo pipefail

BUILD_PACKAGES=(
  build-essential cmake ninja-build pkg-config git ca-certificates
  # gRPC + Protobuf (C++ and the Python plugin)
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libabsl-dev libssl-dev
  # storage
  libsqlite3-dev sqlite3
  # engine: MuJoCo 2.2 and what its CMake config needs, Ceres, Eigen
  libmujoco-dev libqhull-dev libccd-dev libtinyxml2-dev liblodepng-dev libopengl-dev libgl-dev
  libceres-dev libeigen3-dev
  # CLI, config, logging
  libcli11-dev nlohmann-json3-dev libyaml-cpp-dev libfmt-dev
  # tests
  libgtest-dev libgmock-dev
  python3 python3-grpcio python3-protobuf
  # the calib_client package test: a venv (ensurepip's wheels), an offline
  # pip build with Debian's setuptools + wheel, NumPy for the array upload
  python3-venv python3-pip python3-setuptools python3-wheel python3-numpy
  procps openssl
)
# The report test renders calibctl's HTML report in headless Chromium; the
# image's build stage (--build) does not need it.
BROWSER_PACKAGES=(chromium fonts-dejavu-core)
# The binaries' shared libraries (the image checks them with ldd). libceres3
# is for the calibration engine the server links.
RUNTIME_PACKAGES=(
  ca-certificates libgrpc++1.51 libprotobuf32 libsqlite3-0 libmujoco2.2.2 libceres3
  libyaml-cpp0.7 libtinyxml2-9 procps
)

# libFuzzer ships in clang's runtime package; only the fuzz script needs it.
FUZZ_PACKAGES=(clang libclang-rt-14-dev)

packages=("${BUILD_PACKAGES[@]}" "${BROWSER_PACKAGES[@]}")
case "${1:-}" in
  --build) packages=("${BUILD_PACKAGES[@]}") ;;
  --runtime) packages=("${RUNTIME_PACKAGES[@]}") ;;
  --fuzz) packages=("${FUZZ_PACKAGES[@]}") ;;
  "") ;;
  *) echo "install-deps: unknown option $1 (use --build, --runtime or --fuzz)" >&2; exit 2 ;;
esac

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]} == 0)); then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
