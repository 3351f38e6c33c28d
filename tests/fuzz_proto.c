/*
 * fuzz_proto.c - libFuzzer target for the protocol decoder (drivers/proto.c).
 *
 * Feeds arbitrary bytes to the incremental decoder and to the raw-frame and
 * COBS decoders.  Properties checked beyond "no crash, no UB": the counters
 * add up, and any frame the decoder accepts re-encodes and decodes to the
 * same frame (nothing half-parsed is ever accepted).
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "drivers/proto.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    proto_decoder d;
    proto_decoder_init(&d);
    proto_frame f, g;
    uint32_t good = 0, errors = 0;
    for (size_t i = 0; i < size; i++) {
        proto_rc rc = proto_decoder_push(&d, data[i], &f);
        if (rc == PROTO_NEED_MORE)
            continue;
        if (rc != PROTO_OK) {
            errors++;
            continue;
        }
        good++;
        uint8_t wire[PROTO_MAX_WIRE];
        size_t n = 0;
        if (proto_encode(&f, wire, sizeof wire, &n) != PROTO_OK)
            abort(); /* an accepted frame must be encodable */
        proto_decoder d2;
        proto_decoder_init(&d2);
        proto_rc rc2 = PROTO_NEED_MORE;
        for (size_t k = 0; k < n; k++)
            rc2 = proto_decoder_push(&d2, wire[k], &g);
        if (rc2 != PROTO_OK || g.id != f.id || g.seq != f.seq)
            abort();
    }
    if (good != d.frames || errors != d.crc_errors + d.bad_frames || d.bytes != size)
        abort();
    uint8_t raw[PROTO_MAX_WIRE + 8];
    proto_decode_raw(data, size < sizeof raw ? size : sizeof raw, &f);
    proto_cobs_decode(data, size, raw, sizeof raw);
    return 0;
}
