/*
 * cpe_cmd: the host -> MBED command lines (the downlink of the wire format), as portable C99.
 *
 *     $CMD1,<seq>,<wl_mrad_s>,<wr_mrad_s>*<CS>\r\n     wheel speeds, mrad/s, forward positive
 *     $STOP*<CS>\r\n                                   ramp down, then zero current
 *
 * CS is two hex digits (either case), the XOR of every byte strictly between '$' and '*'; the
 * '\r' is optional. seq is a u32 (an optional '+', digits); the speeds are decimal with an
 * optional sign and at most CPE_CMD_WIRE_MAX_MRAD_S either way; leading zeros are allowed. A
 * line is at most CPE_CMD_MAX_LINE bytes before its line ending.
 *
 * The reference is the Rust decoder cpe_protocol::downlink; the host-side tests in
 * tests/differential.rs hold this one to it, verdict for verdict.
 *
 * Freestanding: no allocation, no printf, nothing from libc beyond <stdint.h> and <stddef.h>.
 */
#ifndef CPE_CMD_H
#define CPE_CMD_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Longest accepted line, bytes, before its line ending ("\n" or "\r\n"). */
#define CPE_CMD_MAX_LINE 64

/* The largest wheel speed on the wire, either way, mrad/s. */
#define CPE_CMD_WIRE_MAX_MRAD_S 100000

/* What a line is. The refusals are checked in this order (a line with several faults is
 * refused for the first); cpe_cmd_status_name gives the name the firmware reports. */
typedef enum {
    CPE_CMD_NONE = 0,         /* reader only: no complete line yet */
    CPE_CMD_WHEELS,           /* a valid $CMD1 (and, from cpe_drive_wheels: taken) */
    CPE_CMD_STOP,             /* a valid $STOP */
    CPE_CMD_BLANK,            /* an empty line: ignore it */
    CPE_CMD_TOO_LONG,         /* more than CPE_CMD_MAX_LINE bytes before the line ending */
    CPE_CMD_GARBAGE,          /* a byte outside 0x20..0x7E (other than the final '\r') */
    CPE_CMD_NOT_A_SENTENCE,   /* printable, but no leading '$' (a bring-up command, I/D/S/?) */
    CPE_CMD_MISSING_CHECKSUM, /* no '*' and two hex digits at the end */
    CPE_CMD_BAD_CHECKSUM,     /* the XOR does not match */
    CPE_CMD_UNKNOWN_SENTENCE, /* the tag (up to the first ',') is neither CMD1 nor STOP */
    CPE_CMD_FIELD_COUNT,      /* CMD1 without exactly three fields, or STOP with any */
    CPE_CMD_NOT_A_NUMBER,     /* field `field` is not a decimal number */
    CPE_CMD_OUT_OF_RANGE,     /* field `field` is beyond its wire range */
    CPE_CMD_OVER_LIMIT,       /* field `field` is beyond the firmware's own speed limit */
    CPE_CMD_STALE             /* cpe_drive_wheels: seq not newer than the last one, while driving */
} cpe_cmd_status_t;

/* Field numbers, in line order, for cpe_cmd_t.field. */
#define CPE_CMD_FIELD_SEQ 0u
#define CPE_CMD_FIELD_WL 1u
#define CPE_CMD_FIELD_WR 2u

/* A decoded $CMD1, field for field cpe_protocol::downlink::WheelSpeeds. */
typedef struct {
    uint32_t seq;       /* the sender's counter, wrapping */
    int32_t wl_mrad_s;  /* left wheel (y = +W/2), mrad/s, positive rolls forward */
    int32_t wr_mrad_s;  /* right wheel, mrad/s */
    uint8_t field;      /* the field at fault, for NOT_A_NUMBER, OUT_OF_RANGE, OVER_LIMIT */
} cpe_cmd_t;

/*
 * Classify one complete line: `line` holds `len` bytes without the '\n' (a final '\r' is
 * accepted) and needs no NUL. A $CMD1 speed beyond `limit_mrad_s` either way is OVER_LIMIT
 * (pass CPE_CMD_WIRE_MAX_MRAD_S for the wire's range alone). Fills `out` for WHEELS, and its
 * `field` for the field kinds; returns one of WHEELS, STOP, BLANK or a refusal (never NONE or
 * STALE).
 */
cpe_cmd_status_t cpe_cmd_parse(const char *line, size_t len, int32_t limit_mrad_s, cpe_cmd_t *out);

/* The status's name: "wheels", "stop", "blank", "too_long", "garbage", "not_a_sentence",
 * "missing_checksum", "bad_checksum", "unknown_sentence", "field_count", "not_a_number",
 * "out_of_range", "over_limit", "stale" (and "none"). */
const char *cpe_cmd_status_name(cpe_cmd_status_t s);

/* The name of field `field`: "seq", "wl_mrad_s", "wr_mrad_s" ("?" otherwise). */
const char *cpe_cmd_field_name(unsigned field);

/* Non-zero for the statuses that refuse a line (TOO_LONG .. STALE). */
int cpe_cmd_is_refusal(cpe_cmd_status_t s);

/*
 * A line assembler for a byte stream. Feed every received byte; bounded memory. An over-long
 * line is refused as soon as it is too long (TOO_LONG), and the rest of it is dropped up to
 * its '\n', which yields nothing more.
 */
typedef struct {
    char line[CPE_CMD_MAX_LINE + 1]; /* the line so far (room for a final '\r') */
    uint8_t len;                     /* bytes in `line` */
    uint8_t skipping;                /* inside an over-long line already refused */
    uint8_t done;                    /* the last call completed a line: start anew */
} cpe_cmd_reader_t;

void cpe_cmd_reader_init(cpe_cmd_reader_t *r);

/*
 * Feed one byte. Returns NONE while no line is complete; otherwise the verdict of the line
 * this byte ended (its '\n') or made over-long, as cpe_cmd_parse gives it, with `out` filled
 * likewise. After a verdict, r->line[0 .. r->len) holds the line (without its '\n'; the first
 * CPE_CMD_MAX_LINE + 1 bytes of an over-long one) until the next call.
 */
cpe_cmd_status_t cpe_cmd_reader_feed(cpe_cmd_reader_t *r, uint8_t byte, int32_t limit_mrad_s,
                                     cpe_cmd_t *out);

/* Longest report cpe_cmd_report writes. */
#define CPE_CMD_REPORT_MAX 128

/*
 * The firmware's text report of one verdict, without the "cpe-fw: " prefix and the line
 * ending (the caller adds both), so every build reports alike:
 *
 *     cmd accepted seq=<seq> wl=<wl_mrad_s> wr=<wr_mrad_s>
 *     cmd stop
 *     cmd refused <name>[ <field name>]: "<the line, at most 40 bytes, '?' for unprintable>"
 *
 * `cmd` is the one the verdict filled (read for WHEELS, STALE and the field kinds); `line`,
 * `line_len` the line (a reader's r->line, r->len). Writes at most `cap` bytes and no NUL;
 * returns the length, or 0 if `cap` < CPE_CMD_REPORT_MAX or the status is NONE or BLANK.
 */
size_t cpe_cmd_report(char *buf, size_t cap, cpe_cmd_status_t s, const cpe_cmd_t *cmd,
                      const char *line, size_t line_len);

#ifdef __cplusplus
}
#endif

#endif /* CPE_CMD_H */
