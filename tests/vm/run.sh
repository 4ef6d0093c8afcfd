#!/usr/bin/env bash
# The integration tests that need a real kernel CAN stack (vcan): natively
# when this kernel has vcan and we may create interfaces (root), otherwise in
# one QEMU VM started by virtme-ng, booting the installed Debian kernel with
# this tree shared in. Needs the Release build (build/host-release, or
# PLUMB_HOSTSIM=path/to/plumb-hostsim) and the venv (scripts/test.sh builds
# both; scripts/setup.sh --vm installs qemu, the kernel, virtme-ng).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
HOSTSIM=${PLUMB_HOSTSIM:-$ROOT/build/host-release/plumb-hostsim}
[ -x "$HOSTSIM" ] || { echo "vm tests: build first (cmake --preset host-release && cmake --build --preset host-release)" >&2; exit 2; }

load_gpio_sim() {
  # gpio-sim built by build_gpio_sim.sh for this kernel; optional natively
  local dir=$ROOT/build/gpio-sim
  [ -f "$dir/gpio-sim.ko" ] && [ "$(cat "$dir/kver")" = "$(uname -r)" ] || return 0
  modprobe configfs 2>/dev/null || true
  mountpoint -q /sys/kernel/config || mount -t configfs none /sys/kernel/config
  lsmod | grep -q '^irq_sim' || insmod "$dir/irq-sim.ko"
  lsmod | grep -q '^gpio_sim' || insmod "$dir/gpio-sim.ko"
  export PLUMB_GPIO_SIM=1
}

inside() {
  load_gpio_sim
  modprobe vcan 2>/dev/null || true
  ip link add dev vcan0 type vcan 2>/dev/null || true
  ip link set up vcan0
  # plumb-link's udp_multicast needs a multicast route: the VM has only lo
  if ! ip route get 239.74.163.2 >/dev/null 2>&1; then
    ip link set lo up multicast on
    ip route add 224.0.0.0/4 dev lo 2>/dev/null || true
  fi
  export PLUMB_CAN_IFACE=vcan0 PLUMB_HOSTSIM=$HOSTSIM PATH=$ROOT/.venv/bin:$PATH
  export PLUMB_VM_REPORT=$ROOT/build/vm-report.txt
  cd "$ROOT"
  python -m pytest -q -p no:cacheprovider -o addopts="" tools/tests/vm "$@"
}

if [ "${PLUMB_IN_VM:-0}" = 1 ]; then
  inside "$@"
  exit $?
fi
mkdir -p "$ROOT/build"
rm -f "$ROOT/build/vm-report.txt"
report() { [ -f "$ROOT/build/vm-report.txt" ] && cat "$ROOT/build/vm-report.txt" || true; }

# Native: root, and the kernel makes a vcan interface.
if [ "$(id -u)" -eq 0 ] && modprobe vcan 2>/dev/null && ip link add dev plumbprobe0 type vcan 2>/dev/null; then
  ip link del dev plumbprobe0
  echo "vm tests: this kernel has vcan, running natively"
  rc=0
  inside "$@" || rc=$?
  report
  exit $rc
fi

kernel=$(ls /boot/vmlinuz-* 2>/dev/null | sort -V | tail -n 1 || true)
[ -n "$kernel" ] || { echo "vm tests: no kernel in /boot (apt-get install linux-image-amd64)" >&2; exit 2; }
command -v "$ROOT/.venv/bin/vng" >/dev/null || { echo "vm tests: virtme-ng missing (scripts/setup.sh --vm)" >&2; exit 2; }
kver=${kernel#/boot/vmlinuz-}
"$ROOT/tests/vm/build_gpio_sim.sh" "$kver" "$ROOT/build/gpio-sim"
echo "vm tests: booting $kernel in QEMU (no KVM: about 30 s)"
status=$ROOT/build/vm-status
mkdir -p "$ROOT/build"
rm -f "$status"
# --rwdir: the only place the guest can leave its exit status for us.
args=""
[ $# -eq 0 ] || args=$(printf ' %q' "$@")
PATH=$ROOT/.venv/bin:$PATH vng --run "$kernel" --disable-kvm --cpus 2 --memory 2G \
  --rwdir "$ROOT/build" \
  --exec "PLUMB_IN_VM=1 PLUMB_HOSTSIM=$(printf %q "$HOSTSIM") $ROOT/tests/vm/run.sh$args; echo \$? > $status" </dev/null
rc=$(cat "$status" 2>/dev/null || echo 1)
report
echo "vm tests: exit $rc"
exit "$rc"
