#!/usr/bin/env bash
# The noisy-cable sweep: the real `regrasp push --start` through a pty proxy that drops,
# duplicates and bit-flips each byte with probability p each, both ways, to the firmware under
# QEMU; for each rate, SEEDS seeds; prints one line per run and a table (pushed, played exactly,
# nothing played, wrong; upload and push times). Not part of the test suite (minutes per
# rate; a run that fails at 3 % spends its whole 120 s budget).
#
#   bash scripts/link-sweep.sh [RATES] [SEEDS]     e.g.  bash scripts/link-sweep.sh 0,0.1,0.5,1,2,3 10
#
# RATES are percent per fault type (0.5 means 0.5 % dropped, 0.5 % duplicated, 0.5 % flipped).
# Needs scripts/install-deps.sh to have run.
set -euo pipefail
cd "$(dirname "$0")/.."
REGRASP_LINK_SWEEP="${1:-0,0.1,0.5,1,2,3}" REGRASP_LINK_SEEDS="${2:-10}" \
  exec cargo test -q -p regrasp-tests --test link_noise sweep -- --nocapture
