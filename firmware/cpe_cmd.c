/* cpe_cmd: see cpe_cmd.h. C99, freestanding. */
#include "cpe_cmd.h"

static int hex_val(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    return -1;
}

static int same(const char *p, size_t n, const char *tag)
{
    size_t i;
    for (i = 0; i < n; i++) {
        if (tag[i] == '\0' || tag[i] != p[i]) {
            return 0;
        }
    }
    return tag[n] == '\0';
}

/* One decimal field p[0 .. n): an optional '+' (or '-' if `is_signed`), then one or more
 * digits. Its magnitude, saturated just past `max`, goes to *mag and its sign to *neg.
 * Returns NOT_A_NUMBER, OUT_OF_RANGE, or NONE if it is a number within `max`. */
static cpe_cmd_status_t number(const char *p, size_t n, int is_signed, uint32_t max,
                               uint32_t *mag, int *neg)
{
    size_t i = 0;
    uint32_t v = 0;
    int over = 0;
    *neg = 0;
    if (n > 0 && (p[0] == '+' || (is_signed && p[0] == '-'))) {
        *neg = p[0] == '-';
        i = 1;
    }
    if (i == n) {
        return CPE_CMD_NOT_A_NUMBER;
    }
    for (; i < n; i++) {
        uint32_t d;
        if (p[i] < '0' || p[i] > '9') {
            return CPE_CMD_NOT_A_NUMBER;
        }
        d = (uint32_t)(p[i] - '0');
        /* v * 10 + d > max, without overflow; once over, stay over (the rest must still be
         * digits). */
        if (over || v > (max - d) / 10u) {
            over = 1;
        } else {
            v = v * 10u + d;
        }
    }
    *mag = v;
    return over ? CPE_CMD_OUT_OF_RANGE : CPE_CMD_NONE;
}

static int32_t signed_mag(uint32_t mag, int neg)
{
    /* mag <= CPE_CMD_WIRE_MAX_MRAD_S here, so both fit. */
    return neg ? -(int32_t)mag : (int32_t)mag;
}

static uint32_t abs32(int32_t v)
{
    return v < 0 ? 0u - (uint32_t)v : (uint32_t)v;
}

/* The three fields after "CMD1,": p[0 .. n). */
static cpe_cmd_status_t wheel_fields(const char *p, size_t n, int32_t limit, cpe_cmd_t *out)
{
    size_t start[3], end[3];
    size_t i, k = 0;
    start[0] = 0;
    for (i = 0; i < n; i++) {
        if (p[i] == ',') {
            if (k == 2) {
                return CPE_CMD_FIELD_COUNT;
            }
            end[k] = i;
            k++;
            start[k] = i + 1;
        }
    }
    if (k != 2) {
        return CPE_CMD_FIELD_COUNT;
    }
    end[2] = n;
    for (k = 0; k < 3; k++) {
        uint32_t mag;
        int neg;
        cpe_cmd_status_t st = number(p + start[k], end[k] - start[k], k != 0,
                                     k == 0 ? 0xFFFFFFFFu : (uint32_t)CPE_CMD_WIRE_MAX_MRAD_S,
                                     &mag, &neg);
        if (st != CPE_CMD_NONE) {
            out->field = (uint8_t)k;
            return st;
        }
        if (k == 0) {
            out->seq = mag;
        } else if (k == 1) {
            out->wl_mrad_s = signed_mag(mag, neg);
        } else {
            out->wr_mrad_s = signed_mag(mag, neg);
        }
    }
    {
        uint32_t lim = limit < 0 ? 0u : (uint32_t)limit;
        if (abs32(out->wl_mrad_s) > lim) {
            out->field = (uint8_t)CPE_CMD_FIELD_WL;
            return CPE_CMD_OVER_LIMIT;
        }
        if (abs32(out->wr_mrad_s) > lim) {
            out->field = (uint8_t)CPE_CMD_FIELD_WR;
            return CPE_CMD_OVER_LIMIT;
        }
    }
    return CPE_CMD_WHEELS;
}

cpe_cmd_status_t cpe_cmd_parse(const char *line, size_t len, int32_t limit_mrad_s, cpe_cmd_t *out)
{
    size_t i, n, tag_len;
    const char *body, *payload;
    int hi, lo;
    uint8_t x = 0;

    if (len > 0 && line[len - 1] == '\r') {
        len--;
    }
    if (len > CPE_CMD_MAX_LINE) {
        return CPE_CMD_TOO_LONG;
    }
    if (len == 0) {
        return CPE_CMD_BLANK;
    }
    for (i = 0; i < len; i++) {
        unsigned char c = (unsigned char)line[i];
        if (c < 0x20u || c > 0x7Eu) {
            return CPE_CMD_GARBAGE;
        }
    }
    if (line[0] != '$') {
        return CPE_CMD_NOT_A_SENTENCE;
    }
    body = line + 1;
    n = len - 1;
    if (n < 3 || body[n - 3] != '*') {
        return CPE_CMD_MISSING_CHECKSUM;
    }
    hi = hex_val(body[n - 2]);
    lo = hex_val(body[n - 1]);
    if (hi < 0 || lo < 0) {
        return CPE_CMD_MISSING_CHECKSUM;
    }
    payload = body;
    n -= 3;
    for (i = 0; i < n; i++) {
        x ^= (uint8_t)payload[i];
    }
    if (x != (uint8_t)((hi << 4) | lo)) {
        return CPE_CMD_BAD_CHECKSUM;
    }
    for (tag_len = 0; tag_len < n && payload[tag_len] != ','; tag_len++) {
    }
    if (same(payload, tag_len, "STOP")) {
        return tag_len == n ? CPE_CMD_STOP : CPE_CMD_FIELD_COUNT;
    }
    if (same(payload, tag_len, "CMD1")) {
        if (tag_len == n) {
            return CPE_CMD_FIELD_COUNT;
        }
        return wheel_fields(payload + tag_len + 1, n - tag_len - 1, limit_mrad_s, out);
    }
    return CPE_CMD_UNKNOWN_SENTENCE;
}

const char *cpe_cmd_status_name(cpe_cmd_status_t s)
{
    switch (s) {
    case CPE_CMD_NONE:
        return "none";
    case CPE_CMD_WHEELS:
        return "wheels";
    case CPE_CMD_STOP:
        return "stop";
    case CPE_CMD_BLANK:
        return "blank";
    case CPE_CMD_TOO_LONG:
        return "too_long";
    case CPE_CMD_GARBAGE:
        return "garbage";
    case CPE_CMD_NOT_A_SENTENCE:
        return "not_a_sentence";
    case CPE_CMD_MISSING_CHECKSUM:
        return "missing_checksum";
    case CPE_CMD_BAD_CHECKSUM:
        return "bad_checksum";
    case CPE_CMD_UNKNOWN_SENTENCE:
        return "unknown_sentence";
    case CPE_CMD_FIELD_COUNT:
        return "field_count";
    case CPE_CMD_NOT_A_NUMBER:
        return "not_a_number";
    case CPE_CMD_OUT_OF_RANGE:
        return "out_of_range";
    case CPE_CMD_OVER_LIMIT:
        return "over_limit";
    case CPE_CMD_STALE:
        return "stale";
    }
    return "?";
}

const char *cpe_cmd_field_name(unsigned field)
{
    switch (field) {
    case CPE_CMD_FIELD_SEQ:
        return "seq";
    case CPE_CMD_FIELD_WL:
        return "wl_mrad_s";
    case CPE_CMD_FIELD_WR:
        return "wr_mrad_s";
    default:
        return "?";
    }
}

int cpe_cmd_is_refusal(cpe_cmd_status_t s)
{
    return s >= CPE_CMD_TOO_LONG && s <= CPE_CMD_STALE;
}

void cpe_cmd_reader_init(cpe_cmd_reader_t *r)
{
    r->len = 0;
    r->skipping = 0;
    r->done = 0;
}

cpe_cmd_status_t cpe_cmd_reader_feed(cpe_cmd_reader_t *r, uint8_t byte, int32_t limit_mrad_s,
                                     cpe_cmd_t *out)
{
    if (r->done) {
        r->len = 0;
        r->done = 0;
    }
    if (r->skipping) {
        if (byte == '\n') {
            r->skipping = 0;
            r->len = 0;
        }
        return CPE_CMD_NONE;
    }
    if (byte == '\n') {
        r->done = 1;
        return cpe_cmd_parse(r->line, r->len, limit_mrad_s, out);
    }
    if (r->len == sizeof r->line) {
        /* A line ending could still come, but the line is too long already (even a final
         * '\r' is in `line`). */
        r->skipping = 1;
        return CPE_CMD_TOO_LONG;
    }
    r->line[r->len++] = (char)byte;
    return CPE_CMD_NONE;
}

/* A bounded output cursor, as in cpe_wire.c. */
typedef struct {
    char *buf;
    size_t cap;
    size_t len;
} out_t;

static void put_char(out_t *w, char c)
{
    if (w->len < w->cap) {
        w->buf[w->len++] = c;
    }
}

static void put_str(out_t *w, const char *s)
{
    while (*s != '\0') {
        put_char(w, *s++);
    }
}

static void put_u32(out_t *w, uint32_t v)
{
    char digits[10];
    size_t n = 0;
    do {
        digits[n++] = (char)('0' + (v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (n > 0u) {
        put_char(w, digits[--n]);
    }
}

static void put_i32(out_t *w, int32_t v)
{
    if (v < 0) {
        put_char(w, '-');
    }
    put_u32(w, abs32(v));
}

size_t cpe_cmd_report(char *buf, size_t cap, cpe_cmd_status_t s, const cpe_cmd_t *cmd,
                      const char *line, size_t line_len)
{
    out_t w;
    size_t i, shown;
    if (cap < CPE_CMD_REPORT_MAX || s == CPE_CMD_NONE || s == CPE_CMD_BLANK) {
        return 0;
    }
    w.buf = buf;
    w.cap = cap;
    w.len = 0;
    if (s == CPE_CMD_WHEELS) {
        put_str(&w, "cmd accepted seq=");
        put_u32(&w, cmd->seq);
        put_str(&w, " wl=");
        put_i32(&w, cmd->wl_mrad_s);
        put_str(&w, " wr=");
        put_i32(&w, cmd->wr_mrad_s);
        return w.len;
    }
    if (s == CPE_CMD_STOP) {
        put_str(&w, "cmd stop");
        return w.len;
    }
    put_str(&w, "cmd refused ");
    put_str(&w, cpe_cmd_status_name(s));
    if (s == CPE_CMD_NOT_A_NUMBER || s == CPE_CMD_OUT_OF_RANGE || s == CPE_CMD_OVER_LIMIT) {
        put_char(&w, ' ');
        put_str(&w, cpe_cmd_field_name(cmd->field));
    }
    put_str(&w, ": \"");
    if (line_len > 0 && line[line_len - 1] == '\r') {
        line_len--;
    }
    shown = line_len > 40u ? 40u : line_len;
    for (i = 0; i < shown; i++) {
        unsigned char c = (unsigned char)line[i];
        put_char(&w, (c < 0x20u || c > 0x7Eu || c == '"') ? '?' : (char)c);
    }
    if (shown < line_len) {
        put_str(&w, "...");
    }
    put_char(&w, '"');
    return w.len;
}
