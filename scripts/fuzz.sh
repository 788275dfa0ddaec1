#!/usr/bin/env bash
# Coverage-guided fuzzing of every decoder (fuzz/, its own workspace), with libFuzzer.
#
#   bash scripts/fuzz.sh build              build every target (instrumented, release + debug assertions)
#   bash scripts/fuzz.sh smoke [SECONDS]    run each target SECONDS (default 5) from its seed corpus;
#                                           prints `fuzz: N passed, M failed` (not part of test-all.sh)
#   bash scripts/fuzz.sh run TARGET SECONDS [ARGS...]
#                                           a long run; grows fuzz/work/TARGET (not committed), prints
#                                           libFuzzer's figures; crashes land in fuzz/artifacts/TARGET
#   bash scripts/fuzz.sh merge TARGET       folds fuzz/work/TARGET into the committed seed corpus
#                                           fuzz/corpus/TARGET: the fewest inputs that keep its coverage
#   bash scripts/fuzz.sh list               the targets
#
# The toolchain: $REGRASP_FUZZ_TOOLCHAIN when set, else nightly when rustup has it or can install
# it (`--profile minimal`), otherwise the stable one: the coverage instrumentation used here (-C passes=sancov-module and LLVM's
# sanitizer-coverage options) is stable rustc; only a sanitizer would need nightly, and the
# decoders fuzzed here forbid unsafe code, so none is used. The flags are cargo-fuzz's, so
# `cargo fuzz run TARGET -s none` in fuzz/ does the same for those who have cargo-fuzz.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"

HOST="$(rustc -vV | sed -n 's/^host: //p')"
export CARGO_TARGET_DIR="${REGRASP_FUZZ_TARGET_DIR:-$PWD/target}"
RUSTFLAGS_FUZZ="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions -Coverflow-checks"

toolchain() {
    # REGRASP_FUZZ_TOOLCHAIN names one (`stable`, `nightly`, a version); CI sets `stable`, which
    # needs no download and is the compiler the rest of the tests use.
    if [ -n "${REGRASP_FUZZ_TOOLCHAIN:-}" ]; then
        echo "+$REGRASP_FUZZ_TOOLCHAIN"
    elif rustup run nightly rustc --version >/dev/null 2>&1; then
        echo "+nightly"
    elif rustup toolchain install nightly --profile minimal >/dev/null 2>&1; then
        echo "+nightly"
    else
        echo "fuzz: nightly not available; using the default toolchain" >&2
        echo ""
    fi
}

targets() { sed -n 's/^name = "\(.*\)"$/\1/p' Cargo.toml | grep -v '^regrasp-fuzz$'; }

# Longest input per target: plans and captures need room, the rest stay small (faster).
max_len() {
    case "$1" in
        plan_bytes|plan_fixed|plan_file|capture_csv|urdf|servo_map) echo 32768 ;;
        *) echo 4096 ;;
    esac
}

build() {
    local tc
    tc="$(toolchain)"
    # --target keeps the instrumentation off build scripts and proc macros (as cargo-fuzz does).
    RUSTFLAGS="$RUSTFLAGS_FUZZ" cargo $tc build --release --bins --target "$HOST" --quiet
}

binary() { echo "$CARGO_TARGET_DIR/$HOST/release/$1"; }

case "${1:-smoke}" in
    list) targets ;;
    build) build ;;
    smoke)
        seconds="${2:-5}"
        build
        passed=0; failed=0
        scratch="$(mktemp -d)"
        trap 'rm -rf "$scratch"' EXIT
        for t in $(targets); do
            mkdir -p "$scratch/$t/corpus" "$scratch/$t/artifacts"
            [ -d "corpus/$t" ] && cp -r "corpus/$t/." "$scratch/$t/corpus/"
            if "$(binary "$t")" "$scratch/$t/corpus" -max_total_time="$seconds" -max_len="$(max_len "$t")" \
                -artifact_prefix="$scratch/$t/artifacts/" -print_final_stats=1 \
                >"$scratch/$t/log" 2>&1; then
                passed=$((passed + 1))
                echo "fuzz: $t ok ($(grep -o 'stat::number_of_executed_units: *[0-9]*' "$scratch/$t/log" | grep -o '[0-9]*$') runs in ${seconds} s)"
            else
                failed=$((failed + 1))
                echo "fuzz: $t FAILED; its log:"
                tail -40 "$scratch/$t/log"
                mkdir -p artifacts/"$t"
                cp "$scratch/$t/artifacts/"* artifacts/"$t"/ 2>/dev/null || true
            fi
        done
        echo "fuzz: $passed passed, $failed failed"
        [ "$failed" -eq 0 ]
        ;;
    run)
        t="$2"; seconds="$3"; shift 3
        build
        mkdir -p "work/$t" "artifacts/$t"
        [ -d "corpus/$t" ] && cp -rn "corpus/$t/." "work/$t/"
        exec "$(binary "$t")" "work/$t" -max_total_time="$seconds" -max_len="$(max_len "$t")" \
            -artifact_prefix="artifacts/$t/" -print_final_stats=1 "$@"
        ;;
    merge)
        t="$2"
        build
        mkdir -p "corpus/$t"
        exec "$(binary "$t")" -set_cover_merge=1 -max_len="$(max_len "$t")" "corpus/$t" "work/$t"
        ;;
    *) echo "usage: $0 build | smoke [SECONDS] | run TARGET SECONDS | merge TARGET | list" >&2; exit 2 ;;
esac
