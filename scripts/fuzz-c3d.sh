#!/usr/bin/env bash
# Builds the C3D reader's fuzzer (clang's libFuzzer with ASan and UBSan; see
# scripts/install-deps.sh --fuzz) and runs it on calib/io/fuzz/c3d_corpus for
# a bounded time. The normal build uses g++ and does not build it; c3d_test
# replays the corpus there.
#   scripts/fuzz-c3d.sh              # 60 s
#   scripts/fuzz-c3d.sh 600          # 10 minutes
#   FUZZ_DIR=/tmp/f scripts/fuzz-c3d.sh 60 -seed=1   # libFuzzer flags after the time
# New inputs go to $FUZZ_DIR/corpus, crashes to $FUZZ_DIR/artifacts; the
# checked-in corpus is only read. To keep a crash as a regression, minimize it
# and copy it into calib/io/fuzz/c3d_corpus:
#   $FUZZ_DIR/c3d_fuzzer -minimize_crash=1 -runs=10000 $FUZZ_DIR/artifacts/crash-...
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh --fuzz >/dev/null
seconds=${1:-60}
shift || true
out=${FUZZ_DIR:-/tmp/calib-fuzz-c3d}
cxx=${CXX_FUZZ:-clang++}
mkdir -p "$out/corpus" "$out/artifacts"

sources=(calib/io/c3d.cc calib/io/c3d_parameters.cc calib/io/c3d_fuzzer.cc)
rebuild=0
[[ -x "$out/c3d_fuzzer" ]] || rebuild=1
for f in "${sources[@]}" calib/io/c3d.h calib/io/c3d_internal.h calib/check.h "$0"; do
  [[ "$f" -nt "$out/c3d_fuzzer" ]] && rebuild=1
done
if ((rebuild)); then
  echo "fuzz-c3d: building $out/c3d_fuzzer with $cxx"
  absl="absl_statusor absl_status absl_strings absl_str_format absl_flat_hash_map"
  # shellcheck disable=SC2046,SC2086  # pkg-config prints lists of flags
  "$cxx" -std=c++20 -O1 -g -fno-omit-frame-pointer \
    -fsanitize=fuzzer,address,undefined,float-cast-overflow \
    -fno-sanitize-recover=undefined,float-cast-overflow \
    -I. $(pkg-config --cflags $absl) "${sources[@]}" $(pkg-config --libs $absl) \
    -o "$out/c3d_fuzzer"
fi

# -max_len: the corpus files are a few KB; longer inputs only cost time.
exec "$out/c3d_fuzzer" -max_total_time="$seconds" -max_len=16384 -timeout=10 \
  -rss_limit_mb=2048 -print_final_stats=1 -dict=calib/io/fuzz/c3d.dict \
  -artifact_prefix="$out/artifacts/" "$@" "$out/corpus" calib/io/fuzz/c3d_corpus
