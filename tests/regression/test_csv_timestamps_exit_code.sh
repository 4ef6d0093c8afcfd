#!/usr/bin/env bash
# Issue 11, item 6 (timestamps): some bad timestamps exited 2 (usage error,
# "configuration refused ... Try --help") instead of 3 (bad input file).
#
# How it showed: a recording whose t_s span overflows a double (the mean
# spacing infinite: -1e308 .. 1e308), one sampled too coarsely for the model
# (w dt >= pi), one sampled so finely that one period is beyond the largest
# window (the default window cannot be designed) all got exit 2 and a hint
# to the options, without naming the file; t_s that did not increase was
# reported at line 3 whatever line it was on.
#
# The fix: host_sim/src/csv.c refuses a t_s that does not increase at its
# line ("t_s does not increase: X after Y") and a span beyond the double
# range (exit 3, naming the file); host_sim/src/offline.c reports a refusal
# of the recording's timing (the sample spacing or time origin refused by
# the model, or the default window of one period at that spacing) as bad
# input, exit 3, "FILE: t_s spacing ... cannot be used with --omega-hz F:
# why". A refusal of an option's value stays a usage error (exit 2).
#
# Usage: test_csv_timestamps_exit_code.sh PLUMB_HOSTSIM WORKDIR
set -u
. "$(dirname "$0")/../cli_check.sh" # check, summary
bin=$1; work=$2
rm -rf "$work"; mkdir -p "$work"; cd "$work"
mk() { # file spacing t0 [rows]
  awk -v s="$2" -v t0="$3" -v n="${4:-300}" 'BEGIN { print "t_s,angle_rad";
    for (i = 0; i < n; i++) printf "%.17g,0.001\n", t0 + i * s }' > "$1"
}
off() { "$bin" offline --input "$1" --output est.csv --estimator "${2:-lsq}" --omega-hz 2 --sigma 1e-5 "${@:3}"; }

printf 't_s,angle_rad\n-1e308,0\n1e308,0\n' > span.csv
check span-overflows 3 "span.csv: t_s spans -1e\\+308 \\.\\. 1e\\+308: more than a double holds" -- off span.csv lsq --window 100
mk coarse.csv 1 0
check too-coarse 3 "coarse.csv: t_s spacing 1 s \\(1 Hz\\) cannot be used with --omega-hz 2: w\\*dt >= pi" -- off coarse.csv
check too-coarse-kf 3 "coarse.csv: t_s spacing 1 s" -- off coarse.csv kf
check too-coarse-ekf 3 "coarse.csv: t_s spacing 1 s" -- off coarse.csv ekf
mk fine.csv 1e-9 0
check too-fine 3 "fine.csv: t_s spacing 1e-09 s .* window too short" -- off fine.csv
mk tiny.csv 1e-300 0
check tiny 3 "tiny.csv: t_s spacing 1e-300 s" -- off tiny.csv
# t_s not increasing: named at its line
{ echo t_s,angle_rad; echo 0,0; echo 0.001,0; echo 0.002,0; echo 0.002,0; echo 0.004,0; } > stuck.csv
check not-increasing 3 "stuck.csv:5: t_s does not increase: 0.002 after 0.002" -- off stuck.csv lsq --window 4
{ echo t_s,angle_rad; echo 1,0; echo 0.5,0; } > back.csv
check decreasing 3 "back.csv:3: t_s does not increase: 0.5 after 1" -- off back.csv lsq --window 4
# an option's value refused is still a usage error, the file being fine
mk good.csv 0.001 0
check option-refused 2 "configuration refused: " -- off good.csv lsq --window 2
check option-omega 2 "configuration refused" -- off good.csv lsq --window 100 --xi 100
[ ! -e est.csv ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL an output after refusals"; }

summary
