#!/usr/bin/env bash
# Issue 11, "Security": the simulator's unlock key (`plumb-hostsim run --key
# KEY | --key-file FILE`), checked at start.
#
# How it showed: there was no key: anyone on the bus could change the
# simulated board's configuration (docs/security.md). The node now refuses
# the privileged commands until UNLOCK with its key; the simulator's key is
# --key, the first line of --key-file, or by default the one derived from its
# fixed device ID (2eb41fb5df, printed at start).
#
# What is checked, before any bus is opened (this test needs none: a good
# key gets as far as the missing interface, exit 1): a KEY that is not 1 to
# 10 hex digits, an unreadable, empty or malformed --key-file, and both
# options at once are usage errors (exit 2) naming the problem; a key file
# others can read is taken with a warning; --help documents both.
#
# Usage: test_security_hostsim_key.sh PLUMB_HOSTSIM WORKDIR
set -u
. "$(dirname "$0")/../cli_check.sh" # check, summary
bin=$1; work=$2
rm -rf "$work"; mkdir -p "$work"; cd "$work"
run=(run --can plumb-no-such-if0 --lockstep --estimator lsq --omega-hz 2 --sigma 1e-5)

check help 0 "--key KEY .*the unlock key" -- "$bin" run --help
check help-file 0 "--key-file FILE" -- "$bin" run --help
for bad in zz 12345678901 0x "" "-1" "1 2"; do
  check "bad-key-[$bad]" 2 "--key must be 1 to 10 hex digits" -- "$bin" "${run[@]}" --key "$bad"
done
check good-key 1 "" -- "$bin" "${run[@]}" --key 0xA1b2C3d4E5
grep -q "key" err.txt && { fail=$((fail+1)); echo "FAIL a good --key refused"; cat err.txt; } || pass=$((pass+1))
check missing-file 2 "--key-file nonexistent.key: No such file" -- "$bin" "${run[@]}" --key-file nonexistent.key
: > empty.key; chmod 600 empty.key
check empty-file 2 "--key-file empty.key is empty" -- "$bin" "${run[@]}" --key-file empty.key
printf 'not-a-key\n' > bad.key; chmod 600 bad.key
check bad-file 2 "the first line is not a key" -- "$bin" "${run[@]}" --key-file bad.key
printf '  2eb41fb5df \r\nsecond line ignored\n' > good.key; chmod 600 good.key
check good-file 1 "" -- "$bin" "${run[@]}" --key-file good.key
grep -q "key" err.txt && { fail=$((fail+1)); echo "FAIL a good --key-file refused or warned"; cat err.txt; } || pass=$((pass+1))
chmod 644 good.key
check loose-file 1 "--key-file good.key is readable by other users" -- "$bin" "${run[@]}" --key-file good.key
check both 2 "--key and --key-file both give the key" -- "$bin" "${run[@]}" --key 1 --key-file good.key

summary
