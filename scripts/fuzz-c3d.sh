#!/usr/bin/env bash
# The C3D reader's fuzzer: scripts/fuzz.sh c3d (kept for existing callers).
#   scripts/fuzz-c3d.sh [SECONDS | Nruns] [libFuzzer flags...]
exec "$(dirname "$0")/fuzz.sh" c3d "$@"
