#!/bin/sh
# bench.sh [--json] - the firmware's speed and size figures (issue 18):
#   fw_insns_per_sample   the sampling interrupt's work without the emulated
#                         plant (sine, controller, interlocks, packing and
#                         SAMPLES encoding), measured under QEMU with
#                         -icount shift=0 (one virtual ns per instruction)
#   fw_cycles_per_sample_est  that times FW_CPI (1.5: Cortex-M4F at 168 MHz with
#                         5 flash wait states behind the ART cache): an
#                         estimate, since QEMU counts instructions, not cycles;
#                         on a board the firmware measures real cycles with the
#                         DWT counter (`probe`: fw_cycles_per_sample); budget 2000
#   fw_flash_kib, fw_ram_kib   the real board's image (budget 128 / 32 KiB),
#                         and the emulated board's (fw_qemu_*)
#   fw_samples_per_s      samples a second the emulated firmware delivers
#                         over its pty to `mountlab probe`, on the host's clock,
#                         with its loss counters (zero expected)
# Needs `make firmware` and ./mountlab.  Prints one JSON object with --json,
# else one line per figure.
here=$(cd "$(dirname "$0")" && pwd)
root=$here/..
M=${MOUNTLAB_BIN:-$root/mountlab}
B=${BUILD:-$root/build}
qelf=$B/firmware/qemu/mountlab-qemu.elf
relf=$B/firmware/f405/mountlab-f405.elf
json=0; [ "${1:-}" = --json ] && json=1
FW_CPI=1.5
N=20000
for f in "$qelf" "$relf" "$M"; do
    [ -e "$f" ] || { echo "bench.sh: $f missing (make firmware mountlab)" >&2; exit 1; }
done
size() { # ELF -> "flash_kib ram_kib"
    arm-none-eabi-size -A "$1" | awk '$1 == ".isr_vector" || $1 == ".text" || $1 == ".ARM.exidx" { f += $2 }
        $1 == ".data" { f += $2; r += $2 } $1 == ".bss" { r += $2 } END { printf "%.1f %.1f", f / 1024, r / 1024 }'
}
set -- $(size "$relf"); flash=$1 ram=$2
set -- $(size "$qelf"); qflash=$1 qram=$2

line=$(timeout 120 qemu-system-arm -M netduinoplus2 -display none -monitor none -serial null -serial null \
    -icount shift=0 -semihosting-config enable=on,target=native,arg=mountlab-qemu,arg=--bench,arg=$N \
    -kernel "$qelf" 2>&1 | grep '^fw_bench')
insns=$(echo "$line" | awk -v n=$N '{ printf "%.0f", $5 / n }')
cycles=$(awk -v i="$insns" -v c=$FW_CPI 'BEGIN { printf "%.0f", i * c }')

tmp=$(mktemp -d)
"$here/qemu.sh" --seed 1 >"$tmp/q.out" 2>"$tmp/q.err" &
qpid=$!
trap 'kill $qpid 2>/dev/null; wait $qpid 2>/dev/null; rm -rf "$tmp"' EXIT INT TERM
port=""; i=0
while [ $i -lt 200 ] && [ -z "$port" ]; do
    [ "$(head -n 1 "$tmp/q.out" | wc -l)" -eq 1 ] && port=$(sed -n '1s/^port //p' "$tmp/q.out")
    [ -z "$port" ] && sleep 0.05; i=$((i + 1))
done
# a first short probe warms QEMU's translation cache (its first second is slow)
"$M" --port "$port" probe --seconds 0.5 --json >/dev/null 2>&1
"$M" --port "$port" probe --seconds 4 --json >"$tmp/p.json" 2>/dev/null
get() { sed -n "s/.*\"$1\": \([0-9.]*\).*/\1/p" "$tmp/p.json" | tail -1; }
sps=$(sed -n 's/.*"samples": [0-9]*, "rate_hz": \([0-9.]*\),.*/\1/p' "$tmp/p.json")
adv=$(sed -n 's/.*"rig": {.*"rate_hz": \([0-9.]*\), "channels".*/\1/p' "$tmp/p.json")
lost=$(get samples_lost); dropped=$(get dropped); crc=$(get crc_errors)

if [ $json -eq 1 ]; then
    printf '{"fw_cycles_per_sample_est": %s, "fw_insns_per_sample": %s, "fw_cpi_assumed": %s, "fw_flash_kib": %s, "fw_ram_kib": %s, "fw_qemu_flash_kib": %s, "fw_qemu_ram_kib": %s, "fw_samples_per_s": %s, "fw_rate_hz": %s, "fw_samples_lost": %s, "fw_dropped": %s, "fw_crc_errors": %s}\n' \
        "${cycles:-null}" "${insns:-null}" "$FW_CPI" "$flash" "$ram" "$qflash" "$qram" "${sps:-null}" "${adv:-null}" \
        "${lost:-null}" "${dropped:-null}" "${crc:-null}"
else
    echo "fw_cycles_per_sample_est $cycles (≤ 2000; $insns instructions x CPI $FW_CPI)"
    echo "fw_flash_kib $flash (≤ 128), fw_ram_kib $ram (≤ 32); emulated image $qflash / $qram"
    echo "fw_samples_per_s $sps over the pty (advertised $adv; lost $lost, dropped $dropped, CRC errors $crc)"
fi
