#!/usr/bin/env bash
# Issue 11, item 2 (the command line): values valid in double but not in
# float32 passed validation.
#
# How it showed: plumb-hostsim offline with --q-r 1e38 --q-v 1e38,
# --x0 1e308,0,0 or --scale 1e308 exited 0 with thousands of NaN or
# infinite rows, marked valid = 1. On the code this test was written
# against, --scale 1e308 was already refused and no non-finite row was
# marked valid any more, but the others (and --sigma 9.7e24 with kf,
# --lsb-rad 1e-13 with kf-q31, --q-r = --q-v = 4.6e18) still exited 0 with
# every row, or thousands of them, NaN.
#
# The fix: the configuration's one validation (plumb_app_config_check,
# reached through plumb_app_init) checks the float32 range of every value
# the sample path uses (firmware/src/f32_range.h): such a run is refused
# as a usage error (exit 2, "configuration refused: ..."), no output is
# written. What is accepted never publishes a non-finite estimate as valid.
#
# Usage: test_config_float32_cli.sh PLUMB_HOSTSIM WORKDIR
set -u
bin=$1; work=$2
rm -rf "$work"; mkdir -p "$work"; cd "$work"
pass=0; fail=0
# 3 s at 1 kHz: alpha_r 1e-3 rad, a 2 Hz oscillation of 1e-4 rad, a little noise
awk 'BEGIN { print "t_s,angle_rad"; srand(11);
  for (i = 0; i < 3000; i++) { t = i * 0.001;
    printf "%.3f,%.17g\n", t, 1e-3 + 1e-4 * cos(2 * 3.141592653589793 * 2 * t + 0.3) + 1e-5 * (rand() - 0.5) } }' > rec.csv
off() { # estimator, then options
  rm -f est.csv
  "$bin" offline --input rec.csv --output est.csv --estimator "$1" --omega-hz 2 --sigma 1e-5 "${@:2}"
}
refused() { # name estimator options...
  local name=$1; shift
  off "$@" >out.txt 2>err.txt; local rc=$?
  if [ "$rc" -eq 2 ] && grep -q "configuration refused" err.txt && [ ! -e est.csv ]; then pass=$((pass+1))
  else fail=$((fail+1)); echo "FAIL $name: rc=$rc (want 2, refused, no output)"; cat err.txt; fi
}
# a run that is accepted: exit 0, and no row marked valid holds a non-finite value
clean() { # name estimator options...
  local name=$1; shift
  off "$@" >out.txt 2>err.txt; local rc=$?
  local bad
  bad=$(awk -F, 'NR > 1 && $2 == 1 { for (i = 3; i <= NF; i++) if ($i ~ /[nN][aA][nN]|[iI][nN][fF]/) { n++; break } } END { print n + 0 }' est.csv 2>/dev/null)
  if [ "$rc" -eq 0 ] && [ "${bad:-1}" -eq 0 ]; then pass=$((pass+1))
  else fail=$((fail+1)); echo "FAIL $name: rc=$rc, $bad valid rows not finite"; cat err.txt; fi
}

# the report
refused q-1e38 kf --q-r 1e38 --q-v 1e38
refused q-1e38-q31 kf-q31 --q-r 1e38 --q-v 1e38
refused x0-1e308 kf --x0 1e308,0,0
refused x0-1e308-q31 kf-q31 --x0 1e308,0,0
refused scale-1e308 lsq --scale 1e308
refused scale-1e308-kf kf --scale 1e308
# around it
refused sigma-9.7e24 kf --sigma 9.7e24
refused sigma-9.7e24-lsq lsq --sigma 9.7e24
refused sigma-1e-30 ekf --sigma 1e-30
refused q-4.6e18 kf --q-r 4.6e18 --q-v 4.6e18
refused x0-1e38 kf --x0 1e38,0,0
refused p0-1e-300 kf --p0 1e-300,1e-300,1e-300
refused eps-1e-300 adaline --eps 1e-300
refused tol-1e-300 adaline --tol 1e-300
refused lsb-1e-13-kf-q31 kf-q31 --lsb-rad 1e-13
refused lsb-1e-13-ekf-q31 ekf-q31 --lsb-rad 1e-13
refused null-1e39 lsq --null 1e39
# what is accepted runs clean, the edges included
for e in kf lsq adaline kf-q31 lsq-q31 adaline-q31 ekf ekf-q31; do
  clean "default-$e" "$e"
  clean "sigma-0.2-$e" "$e" --sigma 0.2 --lsb-rad 1e-6
done
clean q-sigma2 kf --q-r 1e-10 --q-v 1e-10
clean scale-3e38 kf --scale 3e38
clean x0-far kf --x0 1e6,0,0

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
