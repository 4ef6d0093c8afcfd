#!/usr/bin/env bash
# Install everything plumb needs on Debian 12, idempotently:
# apt packages (compiler, CMake, Ninja, cmocka, Eigen, Python venv) and a
# project venv (.venv) with the tools package and its test dependencies.
# With --board, the board's cross toolchain and emulator (gcc-arm-none-eabi,
# libnewlib-arm-none-eabi, qemu-system-arm). With --vm, also what the bus
# integration tests need: QEMU, Debian's kernel (it has vcan) and its
# headers (gpio-sim is built for it), busybox, can-utils, libgpiod, `file`
# (virtme-ng runs it on busybox), and virtme-ng in the venv (the version the
# VM stage is tested with). Enough on a debootstrap --variant=minbase root
# (scripts/fresh-machine.sh checks it). With --fuzz, clang and libFuzzer
# for scripts/fuzz.sh (clang clang-14 libclang-rt-14-dev: the ASan, UBSan
# and libFuzzer runtimes; llvm: llvm-symbolizer for the reports); the
# venv's test extras bring hypothesis for the Python readers' tests.
# With --static, the static analysis gates' tools for scripts/static.sh:
# cppcheck (Debian 12: 2.10, with its MISRA C:2012 addon) and clang-tidy-14
# (the versions the gates are written for; static.sh refuses others), and
# the board's cross compiler (gcc-arm-none-eabi libnewlib-arm-none-eabi),
# whose compile commands cppcheck reads.
# Run as root or as a user with sudo. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

VM=0
BOARD=0
FUZZ=0
STATIC=0
for arg in "$@"; do
  case "$arg" in
    --vm) VM=1 ;;
    --board) BOARD=1 ;;
    --fuzz) FUZZ=1 ;;
    --static) STATIC=1 ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) echo "setup: unknown option $arg (try --help)" >&2; exit 2 ;;
  esac
done

APT_PKGS=(build-essential cmake ninja-build pkg-config libcmocka-dev libeigen3-dev
          libgpiod-dev python3 python3-venv python3-pip ca-certificates)
if [ "$BOARD" = 1 ]; then
  APT_PKGS+=(gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)
fi
if [ "$FUZZ" = 1 ]; then
  APT_PKGS+=(clang clang-14 libclang-rt-14-dev llvm)
fi
if [ "$STATIC" = 1 ]; then
  APT_PKGS+=(cppcheck clang-tidy-14 gcc-arm-none-eabi libnewlib-arm-none-eabi)
fi
if [ "$VM" = 1 ]; then
  # file: virtme-ng checks that busybox is static with `file -L` (and dies
  # without it); kmod: modprobe/depmod for virtme-ng's initramfs and the
  # guest; iproute2: ip link (vcan); xz-utils: Debian's linux-source for
  # gpio-sim; bsdutils (script, for cantools monitor) and util-linux
  # (mount, mountpoint) are essential in every Debian root.
  APT_PKGS+=(qemu-system-x86 linux-image-amd64 busybox-static can-utils gpiod
             iproute2 kmod xz-utils file)
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
    echo "setup: run as root or install sudo" >&2; exit 1; fi
fi

missing=()
for p in "${APT_PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The VM tests build gpio-sim against the headers of the kernel they boot.
if [ "$VM" = 1 ]; then
  kver=$(ls /boot/vmlinuz-* 2>/dev/null | sort -V | tail -n 1 | sed 's|.*/vmlinuz-||')
  if [ -n "$kver" ] && ! dpkg-query -W -f='${Status}' "linux-headers-$kver" 2>/dev/null | grep -q "install ok installed"; then
    echo "setup: installing linux-headers-$kver"
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "linux-headers-$kver"
  fi
fi

# Debian's python3, not whatever python3 comes first on PATH.
PY=/usr/bin/python3
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import sys; sys.exit(0)' 2>/dev/null; then
  rm -rf .venv
  "$PY" -m venv .venv
fi
stamp=.venv/.plumb-tools-stamp
if [ ! -f "$stamp" ] || [ tools/pyproject.toml -nt "$stamp" ]; then
  .venv/bin/pip install -q --upgrade pip
  .venv/bin/pip install -q -e "tools[test]"
  touch "$stamp"
fi
VIRTME_NG=1.42  # the version the VM stage is tested with
if [ "$VM" = 1 ] && { [ ! -x .venv/bin/vng ] ||
    [ "$(.venv/bin/python -c 'import importlib.metadata as m; print(m.version("virtme-ng"))' 2>/dev/null)" != "$VIRTME_NG" ]; }; then
  .venv/bin/pip install -q "virtme-ng==$VIRTME_NG"
fi
echo "setup: ok"
