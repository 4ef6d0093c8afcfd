#!/usr/bin/env bash
# Build gpio-sim (and the irq_sim it needs) out of tree for kernel KVER, from
# Debian's linux-source of that exact version, against the matching
# linux-headers. Debian's kernel lacks gpio-sim; nothing of the kernel source
# is kept in the tree: it is fetched into build/ at test time.
# Usage: tests/vm/build_gpio_sim.sh KVER OUTDIR
set -euo pipefail
KVER=$1
OUT=$(realpath -m "$2")
mkdir -p "$OUT"
if [ -f "$OUT/gpio-sim.ko" ] && [ -f "$OUT/irq-sim.ko" ] && [ "$(cat "$OUT/kver" 2>/dev/null)" = "$KVER" ]; then
  exit 0
fi
VER=$(dpkg-query -W -f='${Version}' "linux-image-$KVER")
HDR=/usr/src/linux-headers-$KVER
[ -d "$HDR" ] || { echo "gpio-sim: $HDR missing (apt-get install linux-headers-$KVER)" >&2; exit 2; }
SERIES=$(echo "$KVER" | cut -d. -f1-2)   # 6.1
work=$OUT/src
rm -rf "$work"
mkdir -p "$work"
cd "$work"
echo "gpio-sim: fetching linux-source-$SERIES $VER"
apt-get download "linux-source-$SERIES=$VER" >/dev/null
dpkg-deb --fsys-tarfile linux-source-"$SERIES"_*.deb \
  | tar -xO "./usr/src/linux-source-$SERIES.tar.xz" \
  | tar -xJ --strip-components=1 \
      "linux-source-$SERIES/drivers/gpio/gpio-sim.c" \
      "linux-source-$SERIES/drivers/gpio/gpiolib.h" \
      "linux-source-$SERIES/kernel/irq/irq_sim.c"
rm -f linux-source-"$SERIES"_*.deb
cp drivers/gpio/gpio-sim.c drivers/gpio/gpiolib.h kernel/irq/irq_sim.c .
# irq_to_desc() is not exported to modules: use the exported entry point.
sed -i 's/handle_simple_irq(irq_to_desc(irqnum))/generic_handle_irq(irqnum)/' irq_sim.c
grep -q 'generic_handle_irq(irqnum)' irq_sim.c || { echo "gpio-sim: irq_sim.c patch did not apply" >&2; exit 1; }
cat > irq_sim_license.c <<'C'
#include <linux/module.h>
MODULE_LICENSE("GPL");
MODULE_DESCRIPTION("irq_sim built as a module for plumb's gpio-sim tests");
C
cat > Makefile <<'M'
obj-m := irq-sim.o gpio-sim.o
irq-sim-objs := irq_sim.o irq_sim_license.o
M
make -s -C "$HDR" M="$work" modules >/dev/null
cp irq-sim.ko gpio-sim.ko "$OUT/"
echo "$KVER" > "$OUT/kver"
echo "gpio-sim: built $OUT/gpio-sim.ko for $KVER"
