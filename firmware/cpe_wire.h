/*
 * cpe_wire: the MBED serial wire format v1, as portable C99.
 *
 * One ASCII line per sample:
 *
 *     $CPE1,<seq>,<t_us>,<enc_l>,<enc_r>,<i_l_ma>,<i_r_ma>,<iref_l_ma>,<iref_r_ma>*<CS>\r\n
 *
 * CS is two upper-case hex digits, the XOR of every byte strictly between '$' and '*'.
 * The reference is the Rust encoder cpe_protocol::wire::encode; the host-side tests in
 * tests/differential.rs check that both produce byte-identical lines.
 *
 * Also here: the counter arithmetic the firmware needs to fill a sample (wrapping 32-bit
 * encoder counts, a 16-bit hardware counter extended to 32 bits, an x4 quadrature decoder).
 *
 * Freestanding: no allocation, no printf, nothing from libc beyond <stdint.h> and <stddef.h>.
 * Every function is reentrant; none keeps global state.
 */
#ifndef CPE_WIRE_H
#define CPE_WIRE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Longest possible line in bytes, "\r\n" included (no NUL is written): "$CPE1," + two u32
 * fields of 10 digits + six i32 fields of 11 characters ("-2147483648") + 7 commas + "*CS"
 * + "\r\n" = 104. A buffer of this size always suffices; the host accepts lines up to 256. */
#define CPE_WIRE_MAX_LINE (6 + 2 * 10 + 6 * 11 + 7 + 3 + 2)

/* One raw sample, field for field the Rust cpe_protocol::wire::Sample. */
typedef struct {
    uint32_t seq;       /* sample counter, +1 per sample, wraps at 2^32 */
    uint32_t t_us;      /* microsecond ticker at sampling, wraps at 2^32 */
    int32_t enc_l;      /* cumulative left encoder counts, forward positive, wrapping */
    int32_t enc_r;      /* cumulative right encoder counts, forward positive, wrapping */
    int32_t i_l_ma;     /* measured left motor current, mA, forward torque positive */
    int32_t i_r_ma;     /* measured right motor current, mA */
    int32_t iref_l_ma;  /* left current reference, mA */
    int32_t iref_r_ma;  /* right current reference, mA */
} cpe_sample_t;

/*
 * Write `s` as one complete wire line into `buf`: '$', payload, '*', checksum, "\r\n".
 *
 * Returns the number of bytes written (at most CPE_WIRE_MAX_LINE), or 0 if `cap` is smaller
 * than this particular line; then the contents of `buf` are unspecified. No NUL terminator
 * is written, so a buffer of exactly CPE_WIRE_MAX_LINE bytes is always enough.
 */
size_t cpe_wire_encode(const cpe_sample_t *s, char *buf, size_t cap);

/* XOR of the `n` bytes at `payload`: pass the bytes strictly between '$' and '*'. */
uint8_t cpe_wire_checksum(const char *payload, size_t n);

/*
 * The two's-complement reading of a wrapping 32-bit counter, as the wire's i32 fields want.
 *
 * Counters are kept as uint32_t so that increments wrap with defined behaviour; converting an
 * out-of-range uint32_t to int32_t with a cast is implementation-defined in C99, so this
 * function does it by arithmetic instead (0x80000000 -> INT32_MIN, 0xFFFFFFFF -> -1).
 */
int32_t cpe_count_to_i32(uint32_t count);

/* The inverse of cpe_count_to_i32 (a conversion to unsigned is defined: modulo 2^32). */
uint32_t cpe_count_from_i32(int32_t value);

/*
 * A free-running 16-bit hardware counter (a timer in encoder mode, a QEI position register
 * truncated to 16 bits) extended to a wrapping 32-bit count.
 *
 * Between two updates the hardware counter must move by less than 2^15 counts either way;
 * the step is then taken as the shortest signed distance modulo 2^16, so the 16-bit wrap
 * of the hardware is invisible and the 32-bit count wraps only at 2^32.
 */
typedef struct {
    uint32_t count;  /* cumulative count, wrapping; read it with cpe_count_to_i32 */
    uint16_t last;   /* hardware value at the previous update */
} cpe_counter16_t;

/* Start tracking the hardware counter, whose current value is `raw`, at count `start`. */
void cpe_counter16_init(cpe_counter16_t *c, uint16_t raw, int32_t start);

/* Account for the hardware counter now reading `raw`; returns the new cumulative count. */
int32_t cpe_counter16_update(cpe_counter16_t *c, uint16_t raw);

/*
 * An x4 quadrature decoder fed with the levels of channels A and B after every edge of
 * either channel. A leading B (AB: 00 -> 10 -> 11 -> 01 -> 00) counts up.
 *
 * A step in which both channels changed means an edge was missed (edges came faster than
 * they were serviced); it cannot be given a direction, so it is not counted but tallied in
 * `errors`, which the firmware reports.
 */
typedef struct {
    uint32_t count;   /* cumulative count, wrapping; read it with cpe_count_to_i32; may be
                       * preset after cpe_quad_init */
    uint32_t errors;  /* illegal transitions seen, wrapping */
    uint8_t ab;       /* last levels, (A << 1) | B */
} cpe_quad_t;

/* Start decoding with count 0 from the current levels `a`, `b` (zero or non-zero). */
void cpe_quad_init(cpe_quad_t *q, unsigned a, unsigned b);

/* Feed the levels after an edge; returns the step taken: -1, 0 or +1. */
int cpe_quad_edge(cpe_quad_t *q, unsigned a, unsigned b);

#ifdef __cplusplus
}
#endif

#endif /* CPE_WIRE_H */
