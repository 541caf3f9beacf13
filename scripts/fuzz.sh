#!/usr/bin/env bash
# Builds one fuzz harness with clang's libFuzzer, ASan and UBSan (a CMake
# build with -DCALIB_FUZZ=ON in its own directory; see scripts/install-deps.sh
# --fuzz) and runs it on its checked-in corpus for a bounded time or number of
# inputs. The normal build uses g++ and replays each corpus as the ctest
# <target>_fuzzer_corpus.
#   scripts/fuzz.sh TARGET [SECONDS | Nruns] [libFuzzer flags...]
#   scripts/fuzz.sh c3d                  # 60 s
#   scripts/fuzz.sh mjcf 600             # 10 minutes
#   scripts/fuzz.sh upload_batch 1000000runs
#   FUZZ_DIR=/tmp/f scripts/fuzz.sh robot_config 60 -seed=1
# Targets:
#   c3d           calib/io/c3d_fuzzer.cc: the C3D reader
#   upload_batch  server/fuzz/upload_batch_fuzzer.cc: UploadSamplesRequest -> BatchChecker
#   robot_config  server/fuzz/robot_config_fuzzer.cc: RobotConfig -> ValidateRobotConfig
#   mjcf          calib/fuzz/mjcf_fuzzer.cc: MJCF -> Model::FromXmlString, ComposeModel
#   mjcf_text     calib/fuzz/mjcf_text_fuzzer.cc: MJCF -> CheckMjcfDocument,
#                 ComposeMjcfText (no MuJoCo; ~100x the inputs per second)
#   shadow_calibration  formats/fuzz/shadow_calibration_fuzzer.cc: calibration.yaml ->
#                 ParseShadowCalibration, ImportShadowCalibration
# New inputs go to $FUZZ_DIR/TARGET/corpus, crashes to $FUZZ_DIR/TARGET/artifacts;
# the checked-in corpus is only read. To keep a crash as a regression,
# minimize it and copy it into the target's corpus folder:
#   $FUZZ_DIR/build/<dir>/<target>_fuzzer -minimize_crash=1 -runs=10000 <crash file>
set -euo pipefail
cd "$(dirname "$0")/.."

usage() { sed -n '7,20p' "$0" >&2; exit 2; }
target=${1:-}
# -max_len: each corpus's largest seed fits; longer inputs only cost time
# (and for MJCF, giant models dominate a run).
case "$target" in
  c3d) dir=calib/io corpus=calib/io/fuzz/c3d_corpus max_len=16384 dict=calib/io/fuzz/c3d.dict ;;
  upload_batch) dir=server/fuzz corpus=server/fuzz/upload_batch_corpus max_len=16384 dict= ;;
  robot_config)
    dir=server/fuzz corpus=server/fuzz/robot_config_corpus max_len=16384
    dict=server/fuzz/robot_config.dict ;;
  mjcf) dir=calib/fuzz corpus=calib/fuzz/mjcf_corpus max_len=12288 dict=calib/fuzz/mjcf.dict ;;
  # Above the harness's tight 16 KiB max_bytes, so that branch is reachable.
  mjcf_text)
    dir=calib/fuzz corpus=calib/fuzz/mjcf_corpus max_len=17000 dict=calib/fuzz/mjcf.dict ;;
  shadow_calibration)
    dir=formats/fuzz corpus=formats/fuzz/shadow_calibration_corpus max_len=8192 dict= ;;
  *) usage ;;
esac
budget=${2:-60}
shift $(($# < 2 ? $# : 2))
case "$budget" in
  *runs) limit=(-runs="${budget%runs}") ;;
  *[!0-9]* | "") usage ;;
  *) limit=(-max_total_time="$budget") ;;
esac

scripts/install-deps.sh --fuzz >/dev/null
out=${FUZZ_DIR:-/tmp/calib-fuzz}
bin=${target}_fuzzer
mkdir -p "$out/$target/corpus" "$out/$target/artifacts"
# -O1 without NDEBUG: the engine's asserts stay on under the fuzzer.
launcher=()
command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache
                                         -DCMAKE_C_COMPILER_LAUNCHER=ccache)
if [[ ! -f "$out/build/CMakeCache.txt" ]]; then
  cmake -S . -B "$out/build" -G Ninja -DCALIB_FUZZ=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER="${CC_FUZZ:-clang}" -DCMAKE_CXX_COMPILER="${CXX_FUZZ:-clang++}" \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g" \
    "${launcher[@]}" >/dev/null
fi
echo "fuzz: building $out/build/$dir/$bin" >&2
cmake --build "$out/build" --target "$bin" -j "${FUZZ_JOBS:-2}" >&2

flags=(-max_len="$max_len" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1
       -artifact_prefix="$out/$target/artifacts/")
[[ -n "$dict" ]] && flags+=(-dict="$dict")
exec "$out/build/$dir/$bin" "${limit[@]}" "${flags[@]}" "$@" "$out/$target/corpus" "$corpus"
