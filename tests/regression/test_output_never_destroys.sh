#!/usr/bin/env bash
# Issue 11, item 3: the offline runner could destroy files.
#
# How it showed: `plumb-hostsim offline --input F --output F` overwrote the
# recording with estimates (exit 0); as root, --output /dev/full replaced the
# device node with a regular file; an output that was a symbolic link, a
# FIFO or a read-only file was replaced the same way (the temporary file was
# renamed over whatever was at the path); --save-weights could name the
# input or the output and replace it.
#
# The fix (host_sim/src/offline.c, check_output / check_distinct /
# write_output): before any work, each output (--output, --save-weights) must
# be a writable regular file or not exist yet, in a directory that can take
# the temporary; a symbolic link, a device, a FIFO, a directory or a
# read-only file is refused (exit 4, "cannot write PATH: why"), and so is an
# output that is the same file (inode, or the same resolved name) as the
# input, the --weights file or the other output. On any refusal nothing is
# written: the input, the thing at the output path and the weights are as
# they were. The temporary is a new file (O_EXCL), never through a link, and
# takes the replaced file's permissions; the path is checked again just
# before the rename.
#
# Usage: test_output_never_destroys.sh PLUMB_HOSTSIM WORKDIR
set -u
bin=$1; work=$2
rm -rf "$work"; mkdir -p "$work"; cd "$work"
pass=0; fail=0
ok() { pass=$((pass+1)); }
bad() { fail=$((fail+1)); echo "FAIL $*"; }
check() { # name expected_rc pattern -- command...
  local name=$1 want=$2 pat=$3; shift 4
  "$@" >out.txt 2>err.txt; local rc=$?
  if [ "$rc" -eq "$want" ] && { [ -z "$pat" ] || grep -qE -- "$pat" out.txt err.txt; }; then ok;
  else bad "$name: rc=$rc (want $want), pattern '$pat'"; cat err.txt; fi
}
awk 'BEGIN { print "t_s,angle_rad,true_alpha_r,true_alpha_c,true_alpha_s";
            for (i = 0; i < 300; i++) printf "%.3f,0.001,1e-3,0,0\n", i * 0.001 }' > rec.csv
sum=$(cksum < rec.csv)
intact() { [ "$(cksum < "$1")" = "$sum" ] && ok || bad "$1 changed"; }
opts=(--estimator lsq --omega-hz 2 --sigma 1e-5 --window 100)
no_tmp() { ls ./*.tmp* >/dev/null 2>&1 && { bad "temporary left: $(ls ./*.tmp*)"; rm -f ./*.tmp*; } || ok; }

# the output is the input: by the same name, another spelling, a hard link
cp rec.csv in.csv
check same-name 4 "cannot write in.csv: --output is the same file as --input in.csv" -- \
  "$bin" offline --input in.csv --output in.csv "${opts[@]}"
[ "$(cksum < in.csv)" = "$sum" ] && ok || bad "in.csv overwritten by its estimates"
check other-spelling 4 "same file as --input" -- "$bin" offline --input in.csv --output ./in.csv "${opts[@]}"
ln in.csv hard.csv
check hard-link 4 "same file as --input" -- "$bin" offline --input in.csv --output hard.csv "${opts[@]}"
[ "$(cksum < in.csv)" = "$sum" ] && ok || bad "in.csv overwritten through a hard link"
no_tmp

# a symbolic link: refused, the link and its target as they were
cp rec.csv target.csv
ln -s target.csv link.csv
check symlink 4 "cannot write link.csv: a symbolic link, refused" -- \
  "$bin" offline --input rec.csv --output link.csv "${opts[@]}"
[ -L link.csv ] && [ "$(readlink link.csv)" = target.csv ] && ok || bad "link.csv replaced"
intact target.csv
ln -s /nonexistent/dangling dangling.csv
check dangling-symlink 4 "a symbolic link, refused" -- "$bin" offline --input rec.csv --output dangling.csv "${opts[@]}"
[ -L dangling.csv ] && ok || bad "dangling.csv replaced"
ln -s rec.csv self.csv
check symlink-to-input 4 "cannot write self.csv" -- "$bin" offline --input rec.csv --output self.csv "${opts[@]}"
intact rec.csv

# not a regular file: a FIFO, a directory, a device (root only)
mkfifo fifo
check fifo 4 "cannot write fifo: a FIFO, refused" -- "$bin" offline --input rec.csv --output fifo "${opts[@]}"
[ -p fifo ] && ok || bad "fifo replaced"
mkdir adir
check directory 4 "cannot write adir: a directory, refused" -- "$bin" offline --input rec.csv --output adir "${opts[@]}"
[ -d adir ] && ok || bad "adir replaced"
if [ "$(id -u)" = 0 ] && mknod full c 1 7 2>/dev/null; then # as /dev/full
  check device 4 "cannot write full: a character device, refused" -- \
    "$bin" offline --input rec.csv --output full "${opts[@]}"
  [ -c full ] && ok || bad "the device node full was replaced by a regular file"
  check save-weights-device 4 "cannot write full: a character device" -- \
    "$bin" offline --input rec.csv --output e.csv --estimator adaline --omega-hz 2 --sigma 1e-5 \
    --window 100 --train --save-weights full
  [ -c full ] && ok || bad "the device node full was replaced by --save-weights"
else
  echo "(not root: no device node test)"
fi

# a read-only file: refused, left as it is (also as root)
cp rec.csv ro.csv; chmod 444 ro.csv
check read-only 4 "cannot write ro.csv: a read-only file, refused" -- \
  "$bin" offline --input rec.csv --output ro.csv "${opts[@]}"
intact ro.csv
no_tmp

# --save-weights: not the input, not the output; the --output not the --weights
w=(--estimator adaline --omega-hz 2 --sigma 1e-5 --window 100)
check save-weights-is-input 4 "cannot write rec.csv: --save-weights is the same file as --input" -- \
  "$bin" offline --input rec.csv --output e.csv "${w[@]}" --train --save-weights rec.csv
intact rec.csv
[ ! -e e.csv ] && ok || bad "e.csv written although the run was refused"
check save-weights-is-output 4 "cannot write ./e.csv: --save-weights is the same file as --output e.csv" -- \
  "$bin" offline --input rec.csv --output e.csv "${w[@]}" --train --save-weights ./e.csv
[ ! -e e.csv ] && ok || bad "e.csv written although the run was refused"
check save-weights-symlink 4 "cannot write link.csv: a symbolic link" -- \
  "$bin" offline --input rec.csv --output e.csv "${w[@]}" --train --save-weights link.csv
intact target.csv
check train-save 0 "weights written to w.bin" -- "$bin" offline --input rec.csv --output e.csv "${w[@]}" --train --save-weights w.bin
wsum=$(cksum < w.bin)
check output-is-weights 4 "cannot write w.bin: --output is the same file as --weights w.bin" -- \
  "$bin" offline --input rec.csv --output w.bin "${w[@]}" --weights w.bin
[ "$(cksum < w.bin)" = "$wsum" ] && ok || bad "w.bin replaced by estimates"
# the weights may be saved over the file they were loaded from (a new version)
check save-over-weights 0 "version 2" -- "$bin" offline --input rec.csv --output e.csv "${w[@]}" --weights w.bin --train --save-weights w.bin

# an existing writable output is replaced, keeping its permissions
echo old > out.csv; chmod 600 out.csv
check replace-ok 0 "" -- "$bin" offline --input rec.csv --output out.csv "${opts[@]}"
[ "$(head -1 out.csv)" = "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2,flags" ] && ok || bad "out.csv not written"
[ "$(stat -c %a out.csv)" = 600 ] && ok || bad "out.csv mode $(stat -c %a out.csv), was 600"
# a directory that cannot take the temporary: refused before any work
check no-dir 4 "cannot write /nonexistent/d/e.csv: directory /nonexistent/d" -- \
  "$bin" offline --input rec.csv --output /nonexistent/d/e.csv "${opts[@]}"
no_tmp
intact rec.csv

echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
