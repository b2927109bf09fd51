/* cpe_wire: see cpe_wire.h. C99, freestanding. */
#include "cpe_wire.h"

/* A bounded output cursor: writes past `cap` are not made but remembered in `overflow`, so
 * the formatting code needs no check of its own after every byte. */
typedef struct {
    char *buf;
    size_t cap;
    size_t len;
    int overflow;
} writer_t;

static void put_char(writer_t *w, char c)
{
    if (w->len < w->cap) {
        w->buf[w->len++] = c;
    } else {
        w->overflow = 1;
    }
}

static void put_u32(writer_t *w, uint32_t v)
{
    char digits[10]; /* 4294967295 */
    size_t n = 0;
    do {
        digits[n++] = (char)('0' + (v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (n > 0u) {
        put_char(w, digits[--n]);
    }
}

static void put_i32(writer_t *w, int32_t v)
{
    if (v < 0) {
        put_char(w, '-');
        /* Negating in unsigned arithmetic is defined for INT32_MIN too. */
        put_u32(w, 0u - cpe_count_from_i32(v));
    } else {
        put_u32(w, (uint32_t)v);
    }
}

uint8_t cpe_wire_checksum(const char *payload, size_t n)
{
    uint8_t x = 0;
    size_t i;
    for (i = 0; i < n; i++) {
        x ^= (uint8_t)payload[i];
    }
    return x;
}

size_t cpe_wire_encode(const cpe_sample_t *s, char *buf, size_t cap)
{
    static const char hex[] = "0123456789ABCDEF";
    static const char tag[] = "$CPE1";
    writer_t w;
    const char *p;
    uint8_t cs;

    w.buf = buf;
    w.cap = cap;
    w.len = 0;
    w.overflow = 0;

    for (p = tag; *p != '\0'; p++) {
        put_char(&w, *p);
    }
    put_char(&w, ',');
    put_u32(&w, s->seq);
    put_char(&w, ',');
    put_u32(&w, s->t_us);
    put_char(&w, ',');
    put_i32(&w, s->enc_l);
    put_char(&w, ',');
    put_i32(&w, s->enc_r);
    put_char(&w, ',');
    put_i32(&w, s->i_l_ma);
    put_char(&w, ',');
    put_i32(&w, s->i_r_ma);
    put_char(&w, ',');
    put_i32(&w, s->iref_l_ma);
    put_char(&w, ',');
    put_i32(&w, s->iref_r_ma);
    if (w.overflow) {
        return 0;
    }
    cs = cpe_wire_checksum(buf + 1, w.len - 1);
    put_char(&w, '*');
    put_char(&w, hex[cs >> 4]);
    put_char(&w, hex[cs & 0x0Fu]);
    put_char(&w, '\r');
    put_char(&w, '\n');
    return w.overflow ? 0 : w.len;
}

int32_t cpe_count_to_i32(uint32_t count)
{
    if (count <= (uint32_t)INT32_MAX) {
        return (int32_t)count;
    }
    /* count >= 2^31: ~count = 2^32 - 1 - count fits in int32_t, and -x - 1 cannot overflow
     * for x in [0, INT32_MAX]; the result is count - 2^32. */
    return -(int32_t)~count - 1;
}

uint32_t cpe_count_from_i32(int32_t value)
{
    return (uint32_t)value;
}

void cpe_counter16_init(cpe_counter16_t *c, uint16_t raw, int32_t start)
{
    c->count = cpe_count_from_i32(start);
    c->last = raw;
}

int32_t cpe_counter16_update(cpe_counter16_t *c, uint16_t raw)
{
    /* The step modulo 2^16; at or above 2^15 it is a backward step of (2^16 - step).
     * uint16_t promotes to int, so mask instead of relying on the subtraction's type. */
    uint32_t step = ((uint32_t)raw - (uint32_t)c->last) & 0xFFFFu;
    if (step >= 0x8000u) {
        step |= 0xFFFF0000u; /* sign-extend: adding it subtracts 2^16 - step, modulo 2^32 */
    }
    c->count += step;
    c->last = raw;
    return cpe_count_to_i32(c->count);
}

/* Indexed by (previous AB << 2) | current AB. 2 marks an illegal step (both changed). */
static const int8_t quad_step[16] = {
    /* from 00 */ 0, -1, +1, 2,
    /* from 01 */ +1, 0, 2, -1,
    /* from 10 */ -1, 2, 0, +1,
    /* from 11 */ 2, +1, -1, 0,
};

void cpe_quad_init(cpe_quad_t *q, unsigned a, unsigned b)
{
    q->count = 0;
    q->errors = 0;
    q->ab = (uint8_t)(((a != 0u) << 1) | (b != 0u));
}

int cpe_quad_edge(cpe_quad_t *q, unsigned a, unsigned b)
{
    uint8_t ab = (uint8_t)(((a != 0u) << 1) | (b != 0u));
    int step = quad_step[(q->ab << 2) | ab];
    q->ab = ab;
    if (step == 2) {
        q->errors++;
        return 0;
    }
    /* Adding -1 as uint32_t wraps; count is unsigned so this is defined at the extremes. */
    q->count += (uint32_t)step;
    return step;
}
