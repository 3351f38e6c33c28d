#!/bin/sh
# fw_size.sh SIZE FLASH_MAX_KIB RAM_MAX_KIB ELF... - report each firmware
# image's flash (text + data) and RAM (data + bss) in KiB and fail when one
# exceeds the budget (docs/firmware.md).
size=$1 fmax=$2 rmax=$3; shift 3
bad=0
for elf in "$@"; do
    set -- $($size -A "$elf" | awk '$1 == ".isr_vector" || $1 == ".text" || $1 == ".ARM.exidx" { f += $2 }
                                    $1 == ".data" { f += $2; r += $2 } $1 == ".bss" { r += $2 }
                                    END { printf "%.1f %.1f", f / 1024, r / 1024 }')
    ok=$(awk -v f="$1" -v r="$2" -v fm="$fmax" -v rm="$rmax" 'BEGIN { print (f <= fm && r <= rm) ? "ok" : "OVER" }')
    echo "firmware: $(basename "$elf"): flash $1 KiB (max $fmax), RAM $2 KiB (max $rmax) $ok"
    [ "$ok" = ok ] || bad=1
done
exit $bad
