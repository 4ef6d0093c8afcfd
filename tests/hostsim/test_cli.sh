#!/usr/bin/env bash
# plumb-hostsim offline: the command-line contract (exit codes, messages,
# no partial output). Usage: test_cli.sh PLUMB_HOSTSIM WORKDIR
set -u
. "$(dirname "$0")/../cli_check.sh" # check, summary
bin=$1; work=$2
rm -rf "$work"; mkdir -p "$work"; cd "$work"
awk 'BEGIN { print "t_s,angle_rad,true_alpha_r,true_alpha_c,true_alpha_s,extra";
            for (i = 0; i < 600; i++) printf "%.3f,0.001,1e-3,0,0,x\n", i * 0.001 }' > good.csv
run=(offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5)

check help 0 "usage: plumb-hostsim offline" -- "$bin" offline --help
check top-help 0 "Commands:" -- "$bin" --help
check no-command 2 "usage" -- "$bin"
check bad-command 2 "unknown command" -- "$bin" fly
check ok-lsq 0 "estimator loop" -- "$bin" "${run[@]}" --estimator lsq --window 100 --stats
head -1 est.csv | grep -qx "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2,flags" && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL header"; }
[ "$(wc -l < est.csv)" -eq 601 ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL row count"; }
# valid=0 while the window fills (99 rows), then 1
[ "$(awk -F, 'NR>1 && $2==0' est.csv | wc -l)" -eq 99 ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL valid count"; }
check ok-kf 0 "" -- "$bin" "${run[@]}" --estimator kf --kf-form 2 --q-r 0 --q-v 0
check ok-adaline-train 0 "NLMS updates" -- "$bin" "${run[@]}" --estimator adaline --window 100 --train --stats
check missing-estimator 2 "--estimator is required" -- "$bin" offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5
check bad-estimator 2 "must be kf, lsq, adaline, kf-q31, lsq-q31, adaline-q31, ekf or ekf-q31" -- "$bin" "${run[@]}" --estimator pid
check bad-number 2 "not a finite number" -- "$bin" "${run[@]}" --estimator lsq --xi abc
check unknown-option 2 "unknown option" -- "$bin" "${run[@]}" --estimator lsq --frobnicate
check q-pair 2 "go together" -- "$bin" "${run[@]}" --estimator kf --q-r 0
check train-needs-adaline 2 "adaline-q31 only" -- "$bin" "${run[@]}" --estimator lsq --train
check bad-mu 2 "mu outside" -- "$bin" "${run[@]}" --estimator adaline --mu 2
check window-too-big 2 "window K" -- "$bin" "${run[@]}" --estimator lsq --window 100000
check bad-form 2 "kf-form" -- "$bin" "${run[@]}" --estimator kf --kf-form 3
check ok-lsb 0 "" -- "$bin" "${run[@]}" --estimator lsq --window 100 --lsb-rad 1e-6
check bad-lsb 2 "lsb-rad must be > 0" -- "$bin" "${run[@]}" --estimator lsq --lsb-rad 0
check saturating-lsb 0 "600 samples saturated" -- "$bin" "${run[@]}" --estimator lsq --window 100 --lsb-rad 1e-12
# fixed point: codes from --lsb-rad or from a code column, the exact Q.8 columns
check ok-lsq-q31 0 "" -- "$bin" "${run[@]}" --estimator lsq-q31 --window 100 --lsb-rad 1e-6
head -1 est.csv | grep -qx "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2,alpha_r_lsb,alpha_c_lsb,alpha_s_lsb,saturated,flags" && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL q31 header"; }
# good.csv's angle is a constant: code 1000 every sample, a stuck ADC from
# the 256th (docs/faults.md): exact before, no estimate (rejected) after
[ "$(sed -n 201p est.csv | cut -d, -f2,7,10)" = "1,1000.00000000,0" ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL q31 value: $(sed -n 201p est.csv)"; }
[ "$(tail -1 est.csv | cut -d, -f2,3,7)" = "0,nan,nan" ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL q31 stuck: $(tail -1 est.csv)"; }
grep -q "345 samples rejected, no estimate (0 at the rails, 345 stuck, 0 not finite" err.txt && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL q31 stuck warning"; cat err.txt; }
awk 'BEGIN { print "t_s,code"; for (i = 0; i < 300; i++) printf "%.3f,%d\n", i * 0.001, (i % 2) ? 8388607 : -8388608 }' > codes.csv
for e in kf-q31 lsq-q31 adaline-q31 ekf-q31; do
  # every code at the rails: all rejected (docs/faults.md), a warning, exit 0
  check "ok-codes-$e" 0 "300 samples rejected, no estimate \(300 at the rails" -- "$bin" offline --input codes.csv --output est.csv --estimator $e --omega-hz 2 --sigma 1e-5 --window 50 --lsb-rad 1e-9
done
# the ekf: its --stats line (the benchmark parses it), its options
ekf_line='^  ekf: steps [0-9]+ divergences [0-9]+ w_hz [-+0-9.eE]+ sd_w_hz [-+0-9.eEna]+ nis [-+0-9.eEna]+ acquired [01] range_exits [0-9]+ parked [01]$'
check ok-ekf-stats 0 "$ekf_line" -- "$bin" "${run[@]}" --estimator ekf --stats
[ "$(grep -cE "$ekf_line" err.txt)" = 1 ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL ekf stats: not one line"; cat err.txt; }
check ok-ekf-q31-stats 0 "^  ekf-q31: steps [0-9]+ divergences" -- "$bin" "${run[@]}" --estimator ekf-q31 --lsb-rad 1e-6 --stats
check ok-ekf-options 0 "" -- "$bin" "${run[@]}" --estimator ekf --q-w 1e-6 --step-threshold 0
check no-ekf-line 0 "estimator loop" -- "$bin" "${run[@]}" --estimator kf --stats
grep -q "steps" err.txt && { fail=$((fail+1)); echo "FAIL an ekf line for kf"; } || pass=$((pass+1))
check bad-q-w 2 "--q-w must be >= 0" -- "$bin" "${run[@]}" --estimator ekf --q-w -1
check bad-step-threshold 2 "--step-threshold must be >= 0" -- "$bin" "${run[@]}" --estimator ekf --step-threshold -2
check help-ekf 0 "--step-threshold T" -- "$bin" offline --help
check run-help-ekf 0 "--q-w R" -- "$bin" run --help
check ok-adaline-q31-train 0 "adaline-q31: .* NLMS updates" -- "$bin" "${run[@]}" --estimator adaline-q31 --window 100 --lsb-rad 1e-6 --train --stats
sed '6s/,-8388608$/,8388608/' codes.csv > badcode.csv
check bad-code 3 "badcode.csv:6: code is not an integer in -8388608..8388607" -- "$bin" offline --input badcode.csv --output est.csv --estimator lsq-q31 --omega-hz 2 --sigma 1e-5 --window 50
check ok-rate 0 "" -- "$bin" "${run[@]}" --estimator lsq --window 100 --rate-hz 1000
check rate-mismatch 3 "does not match --rate-hz 500" -- "$bin" "${run[@]}" --estimator lsq --window 100 --rate-hz 500
check bad-rate 2 "rate-hz must be a positive number" -- "$bin" "${run[@]}" --estimator lsq --rate-hz x
check hint 2 "Try 'plumb-hostsim offline --help'" -- "$bin" "${run[@]}" --estimator pid

# Trained weights: --train --save-weights writes an image (atomically), --weights
# starts from it; refused for another design or a damaged file; run --help lists it
w=(offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5 --estimator adaline --window 100 --rate-hz 1000)
check save-weights 0 "weights written to w.bin: version 1, crc 0x[0-9A-F]{8}" -- "$bin" "${w[@]}" --train --save-weights w.bin
[ "$(stat -c %s w.bin 2>/dev/null)" = $((112 + 12 * 100 + 4)) ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL w.bin size"; }
[ ! -e w.bin.tmp ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL temporary weights file left"; }
check load-weights 0 "" -- "$bin" "${w[@]}" --weights w.bin
check save-again 0 "version 2," -- "$bin" "${w[@]}" --weights w.bin --train --save-weights w2.bin
check save-over 0 "version 2," -- "$bin" "${w[@]}" --train --save-weights w.bin
check weights-other-window 3 "--weights w.bin: refused: made for another design" -- "$bin" offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5 --estimator adaline --window 120 --rate-hz 1000 --weights w.bin
check weights-other-variant 3 "made for another design" -- "$bin" offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5 --estimator adaline-q31 --window 100 --rate-hz 1000 --lsb-rad 1e-8 --weights w.bin
cp w.bin bad.bin; printf 'X' | dd of=bad.bin bs=1 seek=200 conv=notrunc 2>/dev/null
check weights-corrupt 3 "refused: corrupted \\(CRC mismatch\\)" -- "$bin" "${w[@]}" --weights bad.bin
check weights-missing 3 "--weights nope.bin: No such file" -- "$bin" "${w[@]}" --weights nope.bin
check weights-needs-adaline 2 "--weights applies to --estimator adaline" -- "$bin" offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5 --estimator lsq --weights w.bin
check save-needs-train 2 "--save-weights needs --train" -- "$bin" "${w[@]}" --save-weights w3.bin
check save-unwritable 4 "cannot write /nonexistent/dir/w.bin" -- "$bin" "${w[@]}" --train --save-weights /nonexistent/dir/w.bin
check q31-save-weights 0 "version 1" -- "$bin" offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5 --estimator adaline-q31 --window 100 --rate-hz 1000 --lsb-rad 1e-8 --train --save-weights wq.bin
check q31-load-weights 0 "" -- "$bin" offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5 --estimator adaline-q31 --window 100 --rate-hz 1000 --lsb-rad 1e-8 --weights wq.bin
check q31-other-lsb 3 "made for another design" -- "$bin" offline --input good.csv --output est.csv --omega-hz 2 --sigma 1e-5 --estimator adaline-q31 --window 100 --rate-hz 1000 --lsb-rad 2e-8 --weights wq.bin
check help-weights 0 "--save-weights FILE" -- "$bin" offline --help
check run-help-weights 0 "--weights FILE" -- "$bin" run --help

# Bad input files: exit 3 with FILE:LINE, and no output file left behind.
rm -f est.csv
# data row 298 (file line 300) is 0.5 ms late
awk -F, -v OFS=, 'NR == 300 { $1 = "0.2985" } { print }' good.csv > jitter.csv
check nonuniform 3 "jitter.csv:300: t_s spacing" -- "$bin" offline --input jitter.csv --output est.csv --estimator lsq --omega-hz 2 --sigma 1e-5 --window 100
[ ! -e est.csv ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL partial output left"; }
sed '1s/angle_rad/angle/' good.csv > nocol.csv
check missing-column 3 "nocol.csv:1: header lacks the required column angle_rad" -- "$bin" offline --input nocol.csv --output est.csv --estimator lsq --omega-hz 2 --sigma 1e-5
sed '50s/,0\.001,/,zz,/' good.csv > nan.csv
check bad-value 3 "nan.csv:50: angle_rad is not a finite number" -- "$bin" offline --input nan.csv --output est.csv --estimator lsq --omega-hz 2 --sigma 1e-5
sed '77s/,x$//' good.csv > short.csv
check short-row 3 "short.csv:77: 5 fields, the header has 6" -- "$bin" offline --input short.csv --output est.csv --estimator lsq --omega-hz 2 --sigma 1e-5
cut -d, -f1,2 good.csv > notruth.csv
check train-needs-truth 3 "needs the columns" -- "$bin" offline --input notruth.csv --output est.csv --estimator adaline --omega-hz 2 --sigma 1e-5 --train
check missing-file 3 "cannot open" -- "$bin" offline --input nope.csv --output est.csv --estimator lsq --omega-hz 2 --sigma 1e-5
: > empty.csv
check empty-file 3 "empty file" -- "$bin" offline --input empty.csv --output est.csv --estimator lsq --omega-hz 2 --sigma 1e-5
check unwritable 4 "cannot write" -- "$bin" offline --input good.csv --output /nonexistent/dir/est.csv --estimator lsq --omega-hz 2 --sigma 1e-5 --window 100
[ ! -e est.csv ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL output after errors"; }
# Outputs that are refused (exit 4, nothing replaced; the full set in
# tests/regression/test_output_never_destroys.sh)
cp good.csv in.csv
check output-is-input 4 "cannot write in.csv: --output is the same file as --input" -- "$bin" offline --input in.csv --output in.csv --estimator lsq --omega-hz 2 --sigma 1e-5 --window 100
cmp -s good.csv in.csv && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL the input was overwritten"; }
ln -s in.csv link.csv
check output-symlink 4 "cannot write link.csv: a symbolic link, refused" -- "$bin" offline --input good.csv --output link.csv --estimator lsq --omega-hz 2 --sigma 1e-5 --window 100
check help-output-rules 0 "a symbolic link, a device, a FIFO, a read-only file" -- "$bin" offline --help
check help-exit-codes 0 "4 output refused or cannot be written" -- "$bin" offline --help
# Recording rules (the full set in tests/regression/test_csv_*)
sed '1s/angle_rad/angle_rad,t_s/; 2,$s/$/,0/' good.csv > dupcol.csv
check duplicate-column 3 "dupcol.csv:1: column t_s appears twice" -- "$bin" offline --input dupcol.csv --output est.csv --estimator lsq --omega-hz 2 --sigma 1e-5
{ printf '\xef\xbb\xbf'; cat good.csv; } > bom.csv
check bom 0 "" -- "$bin" offline --input bom.csv --output est.csv --estimator lsq --omega-hz 2 --sigma 1e-5 --window 100

summary
