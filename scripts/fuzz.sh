#!/usr/bin/env bash
# Fuzzing (issue 11): the libFuzzer harnesses of tests/fuzz/ (clang, ASan +
# UBSan, every report fatal) and the Python readers' hypothesis tests, each
# for a bounded time, with the seed corpora of tests/fuzz/corpus/. Fails
# (exit 1) on any crash, leak, sanitizer report, broken property or timeout;
# prints one summary line per harness (executions, coverage, result).
#
#   ./scripts/fuzz.sh                    every harness, PLUMB_FUZZ_SECONDS each
#   ./scripts/fuzz.sh node slcan         only these (csv node config slcan readers)
#
# Environment:
#   PLUMB_FUZZ_SECONDS=60   seconds per harness (the knob: 600 or 3600 for a
#                           longer hunt; the hypothesis tests scale their
#                           example counts with it)
#   PLUMB_FUZZ_STRICT=1     also fail the checks held back for known,
#                           reported defects (tests/fuzz/README.md lists them)
#   PLUMB_FUZZ_KEEP=1       keep the corpus grown in build/fuzz/work/<target>
#                           between runs (default: start from the seeds)
# Needs clang and libFuzzer: scripts/setup.sh --fuzz. Builds in build/fuzz
# (its own CMake project, tests/fuzz/CMakeLists.txt; -j2). A failing input is
# kept in build/fuzz/artifacts/<target>/; reproduce it with
#   build/fuzz/fuzz_<target> build/fuzz/artifacts/<target>/crash-...
set -euo pipefail
cd "$(dirname "$0")/.."

SECS=${PLUMB_FUZZ_SECONDS:-60}
case "$SECS" in ''|*[!0-9]*|0) echo "fuzz: PLUMB_FUZZ_SECONDS must be a whole number of seconds, at least 1" >&2; exit 2 ;; esac
ALL=(csv node config slcan readers)
TARGETS=("$@")
[ ${#TARGETS[@]} -gt 0 ] || TARGETS=("${ALL[@]}")
for t in "${TARGETS[@]}"; do
  case " ${ALL[*]} " in *" $t "*) ;; *) echo "fuzz: unknown target $t (${ALL[*]})" >&2; exit 2 ;; esac
done

BUILD=build/fuzz
CC_BIN=$(command -v clang || true)
CXX_BIN=$(command -v clang++ || true)
if [ -z "$CC_BIN" ] || [ -z "$CXX_BIN" ]; then
  echo "fuzz: clang not found (./scripts/setup.sh --fuzz installs it)" >&2
  exit 2
fi
if [ ! -f "$BUILD/CMakeCache.txt" ] || ! grep -q "^CMAKE_C_COMPILER:.*clang" "$BUILD/CMakeCache.txt"; then
  rm -rf "$BUILD"
  CC="$CC_BIN" CXX="$CXX_BIN" cmake -S tests/fuzz -B "$BUILD" -G Ninja >/dev/null
fi
C_TARGETS=()
for t in "${TARGETS[@]}"; do [ "$t" = readers ] || C_TARGETS+=("fuzz_$t"); done
if [ ${#C_TARGETS[@]} -gt 0 ]; then
  cmake --build "$BUILD" -j2 --target "${C_TARGETS[@]}" >"$BUILD/build.log" 2>&1 || {
    tail -n 40 "$BUILD/build.log" >&2
    echo "fuzz: build failed (full log: $BUILD/build.log)" >&2
    exit 1
  }
fi

# Every sanitizer report is fatal; leaks are checked (LeakSanitizer). The
# scratch files the harnesses write go to a directory of this run.
export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=1:abort_on_error=1:symbolize=1"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:+$UBSAN_OPTIONS:}halt_on_error=1:print_stacktrace=1"
SCRATCH_BASE=/dev/shm
[ -d "$SCRATCH_BASE" ] && [ -w "$SCRATCH_BASE" ] || SCRATCH_BASE=${TMPDIR:-/tmp}
SCRATCH=$(mktemp -d "$SCRATCH_BASE/plumb-fuzz-run.XXXXXX")
trap 'rm -rf "$SCRATCH"' EXIT
export PLUMB_FUZZ_TMPDIR="$SCRATCH"

failed=0
summary=()
t_all=$(date +%s)

run_c() {
  local t=$1 bin=$BUILD/fuzz_$1 seeds=tests/fuzz/corpus/$1
  local work=$BUILD/work/$t art=$BUILD/artifacts/$t log=$BUILD/logs/fuzz_$t.log
  [ "${PLUMB_FUZZ_KEEP:-0}" = 1 ] || rm -rf "$work"
  rm -rf "$art"
  mkdir -p "$work" "$art" "$(dirname "$log")"
  local rc=0 t0 t1
  t0=$(date +%s)
  # -timeout: one input may take this long (a K = 4096 redesign under ASan);
  # the outer timeout catches a harness that hangs outside an input
  timeout -k 10 $((SECS + 300)) "$bin" -max_total_time="$SECS" -timeout=60 -rss_limit_mb=2560 \
    -print_final_stats=1 -artifact_prefix="$art/" "$work" "$seeds" >"$log" 2>&1 || rc=$?
  t1=$(date +%s)
  local execs cov ft corp result
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n 1 | grep -o '[0-9]*' || true)
  ft=$(grep -o 'ft: [0-9]*' "$log" | tail -n 1 | grep -o '[0-9]*' || true)
  corp=$(grep -o 'corp: [0-9]*' "$log" | tail -n 1 | grep -o '[0-9]*' || true)
  local crashes
  crashes=$(find "$art" -type f | head -n 5)
  if [ "$rc" -eq 0 ] && [ -z "$crashes" ] && ! grep -q -E '^==[0-9]+==ERROR|runtime error:|==PLUMB-FUZZ== property failed' "$log"; then
    result=ok
  else
    result="FAILED (exit $rc)"
    failed=1
    echo "---- fuzz_$t: $log (last lines)" >&2
    grep -E 'PLUMB-FUZZ|ERROR|runtime error|SUMMARY|Test unit written|Timeout' "$log" | head -n 20 >&2 || true
    tail -n 15 "$log" >&2
    for c in $crashes; do echo "reproduce: $bin $c" >&2; done
  fi
  local known
  known=$(grep -c '^==PLUMB-FUZZ== known defect seen' "$log" || true)
  [ "$known" -gt 0 ] && result="$result, $known known defect(s) held back (see $log)"
  summary+=("$(printf 'fuzz %-8s %10s executions in %4ss, coverage %5s edges %6s features, corpus %5s: %s' \
    "$t" "${execs:-?}" "$((t1 - t0))" "${cov:-?}" "${ft:-?}" "${corp:-?}" "$result")")
}

run_py() {
  local log=$BUILD/logs/readers.log rc=0 t0 t1
  mkdir -p "$(dirname "$log")"
  t0=$(date +%s)
  PLUMB_FUZZ_SECONDS="$SECS" timeout -k 10 $((SECS * 3 + 300)) .venv/bin/python -m pytest -q \
    -p no:cacheprovider -rw tests/fuzz/test_fuzz_readers.py >"$log" 2>&1 || rc=$?
  t1=$(date +%s)
  local line examples result
  line=$(grep -E '[0-9]+ (passed|failed)' "$log" | tail -n 1 | tr -d '=' | sed 's/^ *//; s/ *$//')
  examples=${PLUMB_FUZZ_EXAMPLES:-$((SECS * 15 > 10 ? SECS * 15 : 10))} # as test_fuzz_readers.py
  if [ "$rc" -eq 0 ]; then result=ok; else result="FAILED (exit $rc)"; failed=1; tail -n 40 "$log" >&2; fi
  grep -q 'known defect held back' "$log" && result="$result, known defect(s) held back (see $log)"
  summary+=("$(printf 'fuzz %-8s %10s examples per test in %4ss (hypothesis: %s): %s' \
    readers "$examples" "$((t1 - t0))" "$line" "$result")")
}

for t in "${TARGETS[@]}"; do
  if [ "$t" = readers ]; then run_py; else run_c "$t"; fi
done

echo "fuzz: $SECS s per harness, seeds from tests/fuzz/corpus, logs in $BUILD/logs"
for s in "${summary[@]}"; do echo "$s"; done
echo "fuzz: $(( $(date +%s) - t_all )) s in all: $([ $failed = 0 ] && echo ok || echo FAILED)"
exit $failed
