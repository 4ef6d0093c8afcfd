# Shared by the command-line tests (tests/hostsim/test_cli.sh,
# tests/regression/test_*.sh): source it after `cd "$work"`.
#   check NAME EXPECTED_RC PATTERN -- COMMAND...
# runs COMMAND (stdout to out.txt, stderr to err.txt) and passes when its exit
# status is EXPECTED_RC and PATTERN (an extended regex; empty: anything)
# matches either output; `summary` prints the counts and exits 1 on a failure.
pass=0; fail=0
check() {
  local name=$1 want=$2 pat=$3; shift 4
  "$@" >out.txt 2>err.txt; local rc=$?
  if [ "$rc" -eq "$want" ] && { [ -z "$pat" ] || grep -qE -- "$pat" out.txt err.txt; }; then pass=$((pass+1));
  else fail=$((fail+1)); echo "FAIL $name: rc=$rc (want $want), pattern '$pat'"; cat err.txt; fi
}
summary() {
  echo "$pass passed, $fail failed"
  [ "$fail" -eq 0 ]
}
