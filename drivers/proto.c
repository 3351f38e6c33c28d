/*
 * proto.c - frames, CRC-32C, COBS and the message table of proto.h.
 *
 * Freestanding: no allocation, no stdio, no libm.  Multi-byte fields are
 * little-endian and doubles IEEE-754 binary64, written byte by byte so the
 * code is independent of the host's endianness and alignment.
 */
#include "drivers/proto.h"

#include <string.h>

/* Payload sizes, in one place: the table below and the codec use them. */
enum {
    SZ_HELLO = 2,
    SZ_DESC = 2 + 1 + 1 + 1 + 1 + 1 + 4 + PROTO_FW_LEN + 8 * PROTO_CHANNELS + 8 * 5,
    SZ_HB = 12,
    SZ_ACK = 16,
    SZ_SAMPLES_HDR = 6,
    SZ_FAULT = 24,
    SZ_ANC_STATUS = 2 + 4 + 8 * 6,
    SZ_CMD_ANC = 2 + 1 + 8 * 3,
    SZ_TAG = 2,
    SZ_CMD_U8 = 3,
    SZ_CMD_F64 = 10,
    SZ_CMD_SOS = 2 + 1 + 8 + 8 * 3 * PROTO_SOS_MAX * 2,
};

#define C2R PROTO_DIR_C2R
#define R2C PROTO_DIR_R2C

/* clang-format off */
const proto_msg_desc proto_msgs[] = {
    {PROTO_HELLO, "HELLO", SZ_HELLO, 0, C2R, 0, "version:u16; rig resets to safe, answers DESCRIPTOR"},
    {PROTO_DESCRIPTOR, "DESCRIPTOR", SZ_DESC, 0, R2C, 0, "version, channels, batch, tests, caps, rate, firmware, scales, limits"},
    {PROTO_HEARTBEAT, "HEARTBEAT", SZ_HB, 0, C2R | R2C, 0, "uptime_ms:u32 flags:u8 last_fault:u8 fault_count:u16 sample_index:u32"},
    {PROTO_ACK, "ACK", SZ_ACK, 0, R2C, 0, "tag:u16 cmd:u8 status:u8 sample_index:u32 detail:f64"},
    {PROTO_SAMPLES, "SAMPLES", SZ_SAMPLES_HDR, 2, R2C, 0, "first_index:u32 count:u8 nch:u8 then count*nch i16 counts"},
    {PROTO_FAULT, "FAULT", SZ_FAULT, 0, R2C, 0, "code:u8 active:u8 count:u16 sample_index:u32 value:f64 limit:f64"},
    {PROTO_ANC_STATUS, "ANC_STATUS", SZ_ANC_STATUS, 0, R2C, 0, "state:u8 why:u8 sample_index:u32 w_re:f64 w_im:f64 ft_re:f64 ft_im:f64 w_max:f64 ft_start:f64 (extension)"},
    {PROTO_SET_TEST, "SET_TEST", SZ_CMD_U8, 0, C2R, 1, "tag:u16 test:u8 (stiffness 0, actuator 1, tuning 2, plunger 3, transmissibility 5)"},
    {PROTO_SET_BIAS, "SET_BIAS", SZ_CMD_F64, 0, C2R, 1, "tag:u16 bias:f64 A"},
    {PROTO_SET_OSC, "SET_OSC", SZ_CMD_F64, 0, C2R, 1, "tag:u16 amplitude:f64 A"},
    {PROTO_SET_FREQ, "SET_FREQ", SZ_CMD_F64, 0, C2R, 1, "tag:u16 frequency:f64 Hz"},
    {PROTO_SET_SHAKER, "SET_SHAKER", SZ_CMD_F64, 0, C2R, 1, "tag:u16 amplitude:f64 mm"},
    {PROTO_SET_SOS, "SET_SOS", SZ_CMD_SOS, 0, C2R, 1, "tag:u16 nsec:u8 gain:f64 b[3][3]:f64 a[3][3]:f64"},
    {PROTO_STREAM, "STREAM", SZ_CMD_U8, 0, C2R, 1, "tag:u16 on:u8"},
    {PROTO_ZERO, "ZERO", SZ_TAG, 0, C2R, 1, "tag:u16; tare displacement and force"},
    {PROTO_SAFE, "SAFE", SZ_TAG, 0, C2R, 1, "tag:u16; bias, oscillation, shaker to 0"},
    {PROTO_SET_FORCE, "SET_FORCE", SZ_CMD_F64, 0, C2R, 1, "tag:u16 amplitude:f64 N (extension)"},
    {PROTO_SET_ANC, "SET_ANC", SZ_CMD_ANC, 0, C2R, 1, "tag:u16 on:u8 tau_s:f64 s_re:f64 s_im:f64 (extension)"},
};
/* clang-format on */
const size_t proto_nmsgs = sizeof proto_msgs / sizeof proto_msgs[0];

int proto_channels_for(uint8_t caps)
{
    return 3 + ((caps & PROTO_CAP_ACCEL) ? 1 : 0) + ((caps & PROTO_CAP_FORCE_E) ? 1 : 0);
}
int proto_channel_accel(const proto_desc *d) { return (d->caps & PROTO_CAP_ACCEL) ? 3 : -1; }
int proto_channel_fe(const proto_desc *d)
{
    return (d->caps & PROTO_CAP_FORCE_E) ? proto_channels_for(d->caps) - 1 : -1;
}

const proto_msg_desc *proto_msg_find(uint8_t id)
{
    for (size_t i = 0; i < proto_nmsgs; i++)
        if (proto_msgs[i].id == id)
            return &proto_msgs[i];
    return NULL;
}

const char *proto_rc_str(proto_rc rc)
{
    static const char *const s[] = {"ok",
                                    "incomplete frame",
                                    "CRC mismatch",
                                    "broken COBS encoding",
                                    "frame too short",
                                    "frame too long",
                                    "unknown message id",
                                    "payload size disagrees with the message table",
                                    "field out of its domain",
                                    "output buffer too small"};
    return (unsigned)rc < sizeof s / sizeof s[0] ? s[rc] : "unknown protocol error";
}

const char *proto_status_str(proto_status st)
{
    static const char *const s[] = {
        "ok",           "refused by an interlock",   "out of range",
        "bad argument", "not supported by this rig", "no HELLO since the rig powered up"};
    return (unsigned)st < PROTO_ST_COUNT ? s[st] : "unknown status";
}

const char *proto_fault_str(proto_fault_code c)
{
    static const char *const s[] = {
        "none",
        "watchdog: console heartbeat lost, drive off",
        "coil current clamped at its rating",
        "set-point refused by an interlock",
        "plunger travel limit: drive off",
        "rig fell behind real time",
        "the rig's simulation failed (a written effect's term is not finite): drive off, "
        "streaming stopped"};
    return (unsigned)c < PROTO_FAULT_COUNT ? s[c] : "unknown fault";
}

/* --- CRC-32C ------------------------------------------------------------ */

/* Reflected polynomial 0x82F63B78, bytewise; a const table so it sits in
 * flash on a microcontroller and is shared by threads without a race. */
static const uint32_t crc_table[256] = {
    0x00000000u, 0xF26B8303u, 0xE13B70F7u, 0x1350F3F4u, 0xC79A971Fu, 0x35F1141Cu, 0x26A1E7E8u, 0xD4CA64EBu,
    0x8AD958CFu, 0x78B2DBCCu, 0x6BE22838u, 0x9989AB3Bu, 0x4D43CFD0u, 0xBF284CD3u, 0xAC78BF27u, 0x5E133C24u,
    0x105EC76Fu, 0xE235446Cu, 0xF165B798u, 0x030E349Bu, 0xD7C45070u, 0x25AFD373u, 0x36FF2087u, 0xC494A384u,
    0x9A879FA0u, 0x68EC1CA3u, 0x7BBCEF57u, 0x89D76C54u, 0x5D1D08BFu, 0xAF768BBCu, 0xBC267848u, 0x4E4DFB4Bu,
    0x20BD8EDEu, 0xD2D60DDDu, 0xC186FE29u, 0x33ED7D2Au, 0xE72719C1u, 0x154C9AC2u, 0x061C6936u, 0xF477EA35u,
    0xAA64D611u, 0x580F5512u, 0x4B5FA6E6u, 0xB93425E5u, 0x6DFE410Eu, 0x9F95C20Du, 0x8CC531F9u, 0x7EAEB2FAu,
    0x30E349B1u, 0xC288CAB2u, 0xD1D83946u, 0x23B3BA45u, 0xF779DEAEu, 0x05125DADu, 0x1642AE59u, 0xE4292D5Au,
    0xBA3A117Eu, 0x4851927Du, 0x5B016189u, 0xA96AE28Au, 0x7DA08661u, 0x8FCB0562u, 0x9C9BF696u, 0x6EF07595u,
    0x417B1DBCu, 0xB3109EBFu, 0xA0406D4Bu, 0x522BEE48u, 0x86E18AA3u, 0x748A09A0u, 0x67DAFA54u, 0x95B17957u,
    0xCBA24573u, 0x39C9C670u, 0x2A993584u, 0xD8F2B687u, 0x0C38D26Cu, 0xFE53516Fu, 0xED03A29Bu, 0x1F682198u,
    0x5125DAD3u, 0xA34E59D0u, 0xB01EAA24u, 0x42752927u, 0x96BF4DCCu, 0x64D4CECFu, 0x77843D3Bu, 0x85EFBE38u,
    0xDBFC821Cu, 0x2997011Fu, 0x3AC7F2EBu, 0xC8AC71E8u, 0x1C661503u, 0xEE0D9600u, 0xFD5D65F4u, 0x0F36E6F7u,
    0x61C69362u, 0x93AD1061u, 0x80FDE395u, 0x72966096u, 0xA65C047Du, 0x5437877Eu, 0x4767748Au, 0xB50CF789u,
    0xEB1FCBADu, 0x197448AEu, 0x0A24BB5Au, 0xF84F3859u, 0x2C855CB2u, 0xDEEEDFB1u, 0xCDBE2C45u, 0x3FD5AF46u,
    0x7198540Du, 0x83F3D70Eu, 0x90A324FAu, 0x62C8A7F9u, 0xB602C312u, 0x44694011u, 0x5739B3E5u, 0xA55230E6u,
    0xFB410CC2u, 0x092A8FC1u, 0x1A7A7C35u, 0xE811FF36u, 0x3CDB9BDDu, 0xCEB018DEu, 0xDDE0EB2Au, 0x2F8B6829u,
    0x82F63B78u, 0x709DB87Bu, 0x63CD4B8Fu, 0x91A6C88Cu, 0x456CAC67u, 0xB7072F64u, 0xA457DC90u, 0x563C5F93u,
    0x082F63B7u, 0xFA44E0B4u, 0xE9141340u, 0x1B7F9043u, 0xCFB5F4A8u, 0x3DDE77ABu, 0x2E8E845Fu, 0xDCE5075Cu,
    0x92A8FC17u, 0x60C37F14u, 0x73938CE0u, 0x81F80FE3u, 0x55326B08u, 0xA759E80Bu, 0xB4091BFFu, 0x466298FCu,
    0x1871A4D8u, 0xEA1A27DBu, 0xF94AD42Fu, 0x0B21572Cu, 0xDFEB33C7u, 0x2D80B0C4u, 0x3ED04330u, 0xCCBBC033u,
    0xA24BB5A6u, 0x502036A5u, 0x4370C551u, 0xB11B4652u, 0x65D122B9u, 0x97BAA1BAu, 0x84EA524Eu, 0x7681D14Du,
    0x2892ED69u, 0xDAF96E6Au, 0xC9A99D9Eu, 0x3BC21E9Du, 0xEF087A76u, 0x1D63F975u, 0x0E330A81u, 0xFC588982u,
    0xB21572C9u, 0x407EF1CAu, 0x532E023Eu, 0xA145813Du, 0x758FE5D6u, 0x87E466D5u, 0x94B49521u, 0x66DF1622u,
    0x38CC2A06u, 0xCAA7A905u, 0xD9F75AF1u, 0x2B9CD9F2u, 0xFF56BD19u, 0x0D3D3E1Au, 0x1E6DCDEEu, 0xEC064EEDu,
    0xC38D26C4u, 0x31E6A5C7u, 0x22B65633u, 0xD0DDD530u, 0x0417B1DBu, 0xF67C32D8u, 0xE52CC12Cu, 0x1747422Fu,
    0x49547E0Bu, 0xBB3FFD08u, 0xA86F0EFCu, 0x5A048DFFu, 0x8ECEE914u, 0x7CA56A17u, 0x6FF599E3u, 0x9D9E1AE0u,
    0xD3D3E1ABu, 0x21B862A8u, 0x32E8915Cu, 0xC083125Fu, 0x144976B4u, 0xE622F5B7u, 0xF5720643u, 0x07198540u,
    0x590AB964u, 0xAB613A67u, 0xB831C993u, 0x4A5A4A90u, 0x9E902E7Bu, 0x6CFBAD78u, 0x7FAB5E8Cu, 0x8DC0DD8Fu,
    0xE330A81Au, 0x115B2B19u, 0x020BD8EDu, 0xF0605BEEu, 0x24AA3F05u, 0xD6C1BC06u, 0xC5914FF2u, 0x37FACCF1u,
    0x69E9F0D5u, 0x9B8273D6u, 0x88D28022u, 0x7AB90321u, 0xAE7367CAu, 0x5C18E4C9u, 0x4F48173Du, 0xBD23943Eu,
    0xF36E6F75u, 0x0105EC76u, 0x12551F82u, 0xE03E9C81u, 0x34F4F86Au, 0xC69F7B69u, 0xD5CF889Du, 0x27A40B9Eu,
    0x79B737BAu, 0x8BDCB4B9u, 0x988C474Du, 0x6AE7C44Eu, 0xBE2DA0A5u, 0x4C4623A6u, 0x5F16D052u, 0xAD7D5351u,
};

uint32_t proto_crc32c(uint32_t crc, const void *buf, size_t n)
{
    const uint32_t *t = crc_table;
    const uint8_t *p = buf;
    crc = ~crc;
    while (n--)
        crc = t[(crc ^ *p++) & 0xFFu] ^ (crc >> 8);
    return ~crc;
}

/* --- COBS ----------------------------------------------------------------- */

size_t proto_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    if (cap < n + n / 254 + 1)
        return 0;
    size_t code_at = 0, o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < n; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = in[i];
            if (++code == 0xFF) {
                out[code_at] = code;
                code_at = o++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return o;
}

size_t proto_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t i = 0, o = 0;
    while (i < n) {
        uint8_t code = in[i++];
        if (code == 0 || i + code - 1 > n)
            return (size_t)-1;
        for (uint8_t k = 1; k < code; k++) {
            if (in[i] == 0 || o >= cap)
                return (size_t)-1;
            out[o++] = in[i++];
        }
        if (code != 0xFF && i < n) {
            if (o >= cap)
                return (size_t)-1;
            out[o++] = 0;
        }
    }
    return o;
}

/* --- field codec ---------------------------------------------------------- */

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}
static void put_u32(uint8_t *p, uint32_t v)
{
    for (int k = 0; k < 4; k++)
        p[k] = (uint8_t)(v >> (8 * k));
}
static void put_f64(uint8_t *p, double d)
{
    uint64_t v;
    memcpy(&v, &d, 8);
    for (int k = 0; k < 8; k++)
        p[k] = (uint8_t)(v >> (8 * k));
}
static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static double get_f64(const uint8_t *p)
{
    uint64_t v = 0;
    for (int k = 0; k < 8; k++)
        v |= (uint64_t)p[k] << (8 * k);
    double d;
    memcpy(&d, &v, 8);
    return d;
}

/* Encode the payload of f into p; returns its length or -1 for a bad field. */
static int payload_encode(const proto_frame *f, uint8_t *p)
{
    switch (f->id) {
    case PROTO_HELLO:
        put_u16(p, f->u.hello_version);
        return SZ_HELLO;
    case PROTO_DESCRIPTOR: {
        const proto_desc *d = &f->u.desc;
        if (d->max_batch == 0 || d->max_batch > PROTO_MAX_BATCH || d->nchannels < 3 ||
            d->nchannels > PROTO_MAX_CHANNELS || d->sos_max > PROTO_SOS_MAX)
            return -1;
        put_u16(p, d->version);
        p[2] = d->nchannels;
        p[3] = d->max_batch;
        p[4] = d->tests;
        p[5] = d->caps;
        p[6] = d->sos_max;
        put_u32(p + 7, d->rate_hz);
        memcpy(p + 11, d->fw, PROTO_FW_LEN);
        uint8_t *q = p + 11 + PROTO_FW_LEN;
        for (int c = 0; c < PROTO_CHANNELS; c++, q += 8)
            put_f64(q, d->scale[c]);
        put_f64(q, d->coil_limit_a);
        put_f64(q + 8, d->gap_current_a);
        put_f64(q + 16, d->travel_mm);
        put_f64(q + 24, d->freq_max_hz);
        put_f64(q + 32, d->plunger_travel_mm);
        return SZ_DESC;
    }
    case PROTO_HEARTBEAT:
        put_u32(p, f->u.hb.uptime_ms);
        p[4] = f->u.hb.flags;
        p[5] = f->u.hb.last_fault;
        put_u16(p + 6, f->u.hb.fault_count);
        put_u32(p + 8, f->u.hb.sample_index);
        return SZ_HB;
    case PROTO_ACK:
        put_u16(p, f->u.ack.tag);
        p[2] = f->u.ack.cmd;
        p[3] = f->u.ack.status;
        put_u32(p + 4, f->u.ack.sample_index);
        put_f64(p + 8, f->u.ack.detail);
        return SZ_ACK;
    case PROTO_SAMPLES: {
        const proto_samples *s = &f->u.samples;
        if (s->count == 0 || s->count > PROTO_MAX_BATCH || s->nchannels < 3 || s->nchannels > PROTO_MAX_CHANNELS ||
            s->count * s->nchannels > PROTO_MAX_VALUES)
            return -1;
        put_u32(p, s->first_index);
        p[4] = s->count;
        p[5] = s->nchannels;
        uint8_t *q = p + SZ_SAMPLES_HDR;
        for (int k = 0; k < s->count; k++)
            for (int c = 0; c < s->nchannels; c++, q += 2)
                put_u16(q, (uint16_t)s->v[k][c]);
        return (int)(q - p);
    }
    case PROTO_FAULT:
        p[0] = f->u.fault.code;
        p[1] = f->u.fault.active;
        put_u16(p + 2, f->u.fault.count);
        put_u32(p + 4, f->u.fault.sample_index);
        put_f64(p + 8, f->u.fault.value);
        put_f64(p + 16, f->u.fault.limit);
        return SZ_FAULT;
    case PROTO_ANC_STATUS: {
        const proto_anc_status *a = &f->u.anc;
        p[0] = a->state;
        p[1] = a->why;
        put_u32(p + 2, a->sample_index);
        put_f64(p + 6, a->w_re);
        put_f64(p + 14, a->w_im);
        put_f64(p + 22, a->ft_re);
        put_f64(p + 30, a->ft_im);
        put_f64(p + 38, a->w_max);
        put_f64(p + 46, a->ft_start);
        return SZ_ANC_STATUS;
    }
    default:
        break;
    }
    /* commands */
    put_u16(p, f->u.cmd.tag);
    switch (f->id) {
    case PROTO_SET_TEST:
        p[2] = f->u.cmd.u.test;
        return SZ_CMD_U8;
    case PROTO_STREAM:
        p[2] = f->u.cmd.u.on;
        return SZ_CMD_U8;
    case PROTO_SET_BIAS:
    case PROTO_SET_OSC:
    case PROTO_SET_FREQ:
    case PROTO_SET_SHAKER:
    case PROTO_SET_FORCE:
        put_f64(p + 2, f->u.cmd.u.value);
        return SZ_CMD_F64;
    case PROTO_SET_ANC:
        p[2] = f->u.cmd.u.anc.on;
        put_f64(p + 3, f->u.cmd.u.anc.tau_s);
        put_f64(p + 11, f->u.cmd.u.anc.s_re);
        put_f64(p + 19, f->u.cmd.u.anc.s_im);
        return SZ_CMD_ANC;
    case PROTO_SET_SOS: {
        const proto_sos *s = &f->u.cmd.u.sos;
        if (s->nsec > PROTO_SOS_MAX)
            return -1;
        p[2] = s->nsec;
        put_f64(p + 3, s->gain);
        uint8_t *q = p + 11;
        for (int k = 0; k < PROTO_SOS_MAX; k++)
            for (int j = 0; j < 3; j++, q += 16) {
                put_f64(q, s->b[k][j]);
                put_f64(q + 8, s->a[k][j]);
            }
        return SZ_CMD_SOS;
    }
    case PROTO_ZERO:
    case PROTO_SAFE:
        return SZ_TAG;
    default:
        return -1;
    }
}

proto_rc proto_encode(const proto_frame *f, uint8_t *out, size_t cap, size_t *len)
{
    uint8_t raw[PROTO_MAX_RAW];
    if (!proto_msg_find(f->id))
        return PROTO_E_UNKNOWN;
    raw[0] = f->id;
    put_u16(raw + 1, f->seq);
    int n = payload_encode(f, raw + PROTO_HDR);
    if (n < 0)
        return PROTO_E_VALUE;
    size_t m = PROTO_HDR + (size_t)n;
    put_u32(raw + m, proto_crc32c(0, raw, m));
    m += PROTO_CRC;
    if (cap < 1)
        return PROTO_E_SPACE;
    size_t w = proto_cobs_encode(raw, m, out, cap - 1);
    if (w == 0)
        return PROTO_E_SPACE;
    out[w++] = 0;
    *len = w;
    return PROTO_OK;
}

/* --- decoder -------------------------------------------------------------- */

static proto_rc payload_decode(uint8_t id, const uint8_t *p, size_t n, proto_frame *f)
{
    const proto_msg_desc *md = proto_msg_find(id);
    if (!md)
        return PROTO_E_UNKNOWN;
    if (md->per_item ? n < md->size : n != md->size)
        return PROTO_E_SIZE;
    switch (id) {
    case PROTO_HELLO:
        f->u.hello_version = get_u16(p);
        return PROTO_OK;
    case PROTO_DESCRIPTOR: {
        proto_desc *d = &f->u.desc;
        d->version = get_u16(p);
        d->nchannels = p[2];
        d->max_batch = p[3];
        d->tests = p[4];
        d->caps = p[5];
        d->sos_max = p[6];
        d->rate_hz = get_u32(p + 7);
        memcpy(d->fw, p + 11, PROTO_FW_LEN);
        d->fw[PROTO_FW_LEN] = 0;
        const uint8_t *q = p + 11 + PROTO_FW_LEN;
        for (int c = 0; c < PROTO_CHANNELS; c++, q += 8)
            d->scale[c] = get_f64(q);
        d->coil_limit_a = get_f64(q);
        d->gap_current_a = get_f64(q + 8);
        d->travel_mm = get_f64(q + 16);
        d->freq_max_hz = get_f64(q + 24);
        d->plunger_travel_mm = get_f64(q + 32);
        /* No range checks here: nothing in the decoder is sized by these
         * fields, and the console must see an absurd descriptor to say which
         * field is wrong (drivers/peer.c validates every field). */
        return PROTO_OK;
    }
    case PROTO_HEARTBEAT:
        f->u.hb.uptime_ms = get_u32(p);
        f->u.hb.flags = p[4];
        f->u.hb.last_fault = p[5];
        f->u.hb.fault_count = get_u16(p + 6);
        f->u.hb.sample_index = get_u32(p + 8);
        return PROTO_OK;
    case PROTO_ACK:
        f->u.ack.tag = get_u16(p);
        f->u.ack.cmd = p[2];
        f->u.ack.status = p[3];
        f->u.ack.sample_index = get_u32(p + 4);
        f->u.ack.detail = get_f64(p + 8);
        return PROTO_OK;
    case PROTO_SAMPLES: {
        proto_samples *s = &f->u.samples;
        s->first_index = get_u32(p);
        s->count = p[4];
        s->nchannels = p[5];
        if (s->count == 0 || s->count > PROTO_MAX_BATCH || s->nchannels < 3 || s->nchannels > PROTO_MAX_CHANNELS ||
            s->count * s->nchannels > PROTO_MAX_VALUES)
            return PROTO_E_VALUE;
        if (n != SZ_SAMPLES_HDR + (size_t)s->count * s->nchannels * 2)
            return PROTO_E_SIZE;
        const uint8_t *q = p + SZ_SAMPLES_HDR;
        memset(s->v, 0, sizeof s->v); /* the channels a frame does not carry read 0 */
        for (int k = 0; k < s->count; k++)
            for (int c = 0; c < s->nchannels; c++, q += 2)
                s->v[k][c] = (int16_t)get_u16(q);
        return PROTO_OK;
    }
    case PROTO_FAULT:
        f->u.fault.code = p[0];
        f->u.fault.active = p[1];
        f->u.fault.count = get_u16(p + 2);
        f->u.fault.sample_index = get_u32(p + 4);
        f->u.fault.value = get_f64(p + 8);
        f->u.fault.limit = get_f64(p + 16);
        return PROTO_OK;
    case PROTO_ANC_STATUS: {
        proto_anc_status *a = &f->u.anc;
        a->state = p[0];
        a->why = p[1];
        a->sample_index = get_u32(p + 2);
        a->w_re = get_f64(p + 6);
        a->w_im = get_f64(p + 14);
        a->ft_re = get_f64(p + 22);
        a->ft_im = get_f64(p + 30);
        a->w_max = get_f64(p + 38);
        a->ft_start = get_f64(p + 46);
        return PROTO_OK;
    }
    default:
        break;
    }
    f->u.cmd.id = id;
    f->u.cmd.tag = get_u16(p);
    switch (id) {
    case PROTO_SET_TEST:
        f->u.cmd.u.test = p[2];
        return PROTO_OK;
    case PROTO_STREAM:
        f->u.cmd.u.on = p[2];
        return PROTO_OK;
    case PROTO_SET_BIAS:
    case PROTO_SET_OSC:
    case PROTO_SET_FREQ:
    case PROTO_SET_SHAKER:
    case PROTO_SET_FORCE:
        f->u.cmd.u.value = get_f64(p + 2);
        return PROTO_OK;
    case PROTO_SET_ANC:
        f->u.cmd.u.anc.on = p[2];
        f->u.cmd.u.anc.tau_s = get_f64(p + 3);
        f->u.cmd.u.anc.s_re = get_f64(p + 11);
        f->u.cmd.u.anc.s_im = get_f64(p + 19);
        return PROTO_OK;
    case PROTO_SET_SOS: {
        proto_sos *s = &f->u.cmd.u.sos;
        s->nsec = p[2];
        if (s->nsec > PROTO_SOS_MAX)
            return PROTO_E_VALUE;
        s->gain = get_f64(p + 3);
        const uint8_t *q = p + 11;
        for (int k = 0; k < PROTO_SOS_MAX; k++)
            for (int j = 0; j < 3; j++, q += 16) {
                s->b[k][j] = get_f64(q);
                s->a[k][j] = get_f64(q + 8);
            }
        return PROTO_OK;
    }
    default: /* ZERO, SAFE: the tag is all */
        return PROTO_OK;
    }
}

proto_rc proto_decode_raw(const uint8_t *raw, size_t n, proto_frame *out)
{
    if (n < PROTO_HDR + PROTO_CRC)
        return PROTO_E_SHORT;
    size_t m = n - PROTO_CRC;
    if (proto_crc32c(0, raw, m) != get_u32(raw + m))
        return PROTO_E_CRC;
    out->id = raw[0];
    out->seq = get_u16(raw + 1);
    return payload_decode(raw[0], raw + PROTO_HDR, m - PROTO_HDR, out);
}

void proto_decoder_init(proto_decoder *d) { memset(d, 0, sizeof *d); }

proto_rc proto_decoder_push(proto_decoder *d, uint8_t byte, proto_frame *out)
{
    d->bytes++;
    if (byte != 0) {
        if (d->overflow)
            return PROTO_NEED_MORE;
        if (d->n >= sizeof d->buf) {
            /* No frame is this long: garbage; skip to the next delimiter. */
            d->overflow = 1;
            d->n = 0;
            d->bad_frames++;
            return PROTO_E_LONG;
        }
        d->buf[d->n++] = byte;
        return PROTO_NEED_MORE;
    }
    /* A delimiter: whatever came before it is one frame. */
    size_t n = d->n;
    d->n = 0;
    if (d->overflow) {
        d->overflow = 0;
        return PROTO_NEED_MORE;
    }
    if (n == 0)
        return PROTO_NEED_MORE; /* back-to-back delimiters: a sender's resync, harmless */
    uint8_t raw[PROTO_MAX_WIRE];
    size_t m = proto_cobs_decode(d->buf, n, raw, sizeof raw);
    if (m == (size_t)-1) {
        d->bad_frames++;
        return PROTO_E_COBS;
    }
    proto_rc rc = proto_decode_raw(raw, m, out);
    if (rc == PROTO_OK)
        d->frames++;
    else if (rc == PROTO_E_CRC)
        d->crc_errors++;
    else
        d->bad_frames++;
    return rc;
}

int proto_seq_check(proto_seq *s, uint16_t seq, uint32_t *gap)
{
    *gap = 0;
    if (!s->started) {
        s->started = 1;
        s->next = (uint16_t)(seq + 1);
        return 1;
    }
    uint16_t ahead = (uint16_t)(seq - s->next);
    if (ahead >= 0x8000u)
        return 0; /* behind what we have seen: a duplicate or reordered frame */
    *gap = ahead;
    s->next = (uint16_t)(seq + 1);
    return 1;
}
