#!/usr/bin/env bash
# Issue 11, items 6 and 3: `plumb-hostsim run --config-file FILE` (and
# --weights FILE), checked at start.
#
# How it showed: a --config-file path longer than the HAL's buffer (4095
# bytes) was cut silently, so another file (the path's prefix) was the one
# loaded (item 6); a FILE that was a symbolic link or a device node was
# replaced by a regular file at the first SAVE_CONFIG / SAVE_WEIGHTS (the
# temporary file renamed over it; item 3). Both went unnoticed at start.
#
# The fix (host_sim/src/run.c, check_store_file; the HAL in
# hal/linux/hal_misc_linux.c refuses the same): at start, before the bus is
# opened, a path of PATH_MAX bytes or more, an empty one, or a FILE that
# exists and is a symbolic link or not a regular file is a usage error (exit
# 2, naming the option and the file); a FILE that does not exist yet is
# fine (the first save writes it). The checks come before the CAN socket, so
# this test needs no bus: a good FILE gets as far as the (missing) interface,
# exit 1.
#
# Usage: test_config_file_run_options.sh PLUMB_HOSTSIM WORKDIR
set -u
. "$(dirname "$0")/../cli_check.sh" # check, summary
bin=$1; work=$2
rm -rf "$work"; mkdir -p "$work"; cd "$work"
run=(run --can plumb-no-such-if0 --lockstep --estimator lsq --omega-hz 2 --sigma 1e-5)

# a path longer than the system takes: refused, not cut to its prefix
long="$PWD/"; while [ ${#long} -lt 4100 ]; do long+="./"; done; long+="plumb.cfg"
check long-path 2 "--config-file: the path is [0-9]+ bytes, longer than the system takes \\(4095\\)" -- \
  "$bin" "${run[@]}" --config-file "$long"
check long-weights-path 2 "--weights: the path is [0-9]+ bytes" -- "$bin" "${run[@]}" --weights "$long"
check empty-path 2 "--config-file needs a file name" -- "$bin" "${run[@]}" --config-file ""

# a symbolic link, a FIFO, a directory, a device: refused at start, untouched
echo keep > target.cfg; ln -s target.cfg link.cfg
check symlink 2 "--config-file link.cfg is a symbolic link: refused" -- "$bin" "${run[@]}" --config-file link.cfg
[ -L link.cfg ] && [ "$(cat target.cfg)" = keep ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL link.cfg changed"; }
check weights-symlink 2 "--weights link.cfg is a symbolic link" -- "$bin" "${run[@]}" --weights link.cfg
mkfifo fifo.cfg
check fifo 2 "--config-file fifo.cfg is not a regular file" -- "$bin" "${run[@]}" --config-file fifo.cfg
mkdir dir.cfg
check directory 2 "--weights dir.cfg is not a regular file" -- "$bin" "${run[@]}" --weights dir.cfg
if [ "$(id -u)" = 0 ] && mknod null.cfg c 1 3 2>/dev/null; then
  check device 2 "--config-file null.cfg is not a regular file" -- "$bin" "${run[@]}" --config-file null.cfg
  [ -c null.cfg ] && pass=$((pass+1)) || { fail=$((fail+1)); echo "FAIL null.cfg replaced"; }
else
  echo "(not root: no device node test)"
fi

# accepted: a regular file, or none yet (the run then stops at the missing bus)
echo x > plain.cfg
check regular 1 "" -- "$bin" "${run[@]}" --config-file plain.cfg --weights new.bin
grep -q "config-file\|--weights" err.txt && { fail=$((fail+1)); echo "FAIL a good FILE refused"; cat err.txt; } || pass=$((pass+1))
check help 0 "symbolic link or not a regular file" -- "$bin" run --help

summary
