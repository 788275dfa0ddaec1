#!/usr/bin/env bash
# Runs every test of the project, the QEMU ones included, on a fresh machine of this kind:
# installs what is missing first (rustup target, Debian's qemu-system-arm; needs root for apt;
# MuJoCo from PyPI's pinned mujoco wheel into ~/.cache/regrasp, for the physics tests;
# REGRASP_SKIP_PHYSICS=1 leaves those out).
# Both firmware images are built on the way: the QEMU one runs in the emulator tests, the real
# board's (board-stm32f405) is built and measured by tests/tests/stm32f405_image.rs, which fails
# when it outgrows the STM32F405's 1 MiB flash, 128 KiB SRAM or 64 KiB CCM.
# Ends with one line summing up every test binary: `tests: N passed, M failed, K skipped` (skipped = #[ignore]d).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
# MuJoCo for the physics judge (host feature `physics`): a pinned wheel in a cache directory,
# its exports (MUJOCO_DYNAMIC_LINK_DIR, LD_LIBRARY_PATH) for this run. REGRASP_SKIP_PHYSICS=1
# leaves MuJoCo and the physics tests out, saying so.
physics=(--features regrasp-tests/physics)
if [ "${REGRASP_SKIP_PHYSICS:-}" = "1" ]; then
    echo "test-all: REGRASP_SKIP_PHYSICS=1: MuJoCo and the physics tests are left out" >&2
    physics=()
else
    # Assigned first, so that a failed install stops here (eval of nothing would not).
    mujoco_env="$(bash scripts/install-mujoco.sh)"
    eval "$mujoco_env"
fi
# A whole build from scratch (CI's clean checkout): incremental compilation's caches would
# only be written, never read, and cost build time; a developer's `cargo test` keeps them.
export CARGO_INCREMENTAL=0
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
# One build for everything: the physics tests come with the host's feature `physics`, turned on
# through the tests crate so its CLI tests drive the same binary (building the host a second
# time with another feature set would cost minutes).
cargo test --workspace --no-fail-fast "${physics[@]}" 2>&1 | tee "$log" || status=$?
# The firmware's logic (app, servo bus, monitor) on the host, with mock ports: its own
# workspace, built for the host triple instead of the firmware's target (see mcu/Cargo.toml).
host="$(rustc -vV | sed -n 's/^host: //p')"
cargo test --manifest-path mcu/Cargo.toml --lib --features host-test --target "$host" 2>&1 \
  | tee -a "$log" || status=$?
# Sum cargo's per-binary "test result:" lines and the QEMU harness's own "qemu:" line.
awk '
  /^test result:/ { for (i = 1; i <= NF; i++) {
      if ($(i+1) ~ /^passed;?$/) p += $i; if ($(i+1) ~ /^failed;?$/) f += $i;
      if ($(i+1) ~ /^ignored;?$/) g += $i } }
  /^qemu: [0-9]+ passed, [0-9]+ failed$/ { p += $2; f += $4 }
  END { printf "tests: %d passed, %d failed, %d skipped\n", p, f, g }' "$log"
exit "$status"
