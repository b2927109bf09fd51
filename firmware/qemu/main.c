/*
 * cpe-qemu: the firmware's C core on an emulated Cortex-M3 (QEMU lm3s6965evb), writing a
 * deterministic synthetic CPE1 stream on UART0 at 1 kHz, for host tests of cpe-bridge.
 *
 * The pattern is chosen to reach every wrap within seconds:
 *   - seq starts 3000 samples before 2^32, t_us 2.5 s before 2^32 (t_us += 1000 per sample);
 *   - enc_l ramps forward, enc_r backward, at 7 counts per sample, reversing every 2000
 *     samples; both start 1000 samples away from the i32 wrap, so they wrap at sample ~1000
 *     and wrap back at ~3000. They come from simulated 16-bit hardware counters (starting near
 *     the 16-bit wrap) through cpe_counter16_update, as a timer-based encoder would;
 *   - currents follow a sine (period 2.048 s, 1.5 A), the right wheel a quarter period
 *     behind; measured = reference + deterministic noise of -16..15 mA.
 * Firmware text (not starting with '$'): three boot lines, then a status line every 1000 samples.
 *
 * It also reads the host's command lines ($CMD1, $STOP) from UART0 with the firmware's decoder
 * (cpe_cmd.c) and runs them through its speed loop and watchdog (cpe_drive.c), on the synthetic
 * encoder counts and the stream's clock (t_us). It answers every line but a blank one with the
 * firmware's report, and reports the watchdog:
 *     cpe-fw: cmd accepted seq=<seq> wl=<wl_mrad_s> wr=<wr_mrad_s>
 *     cpe-fw: cmd stop
 *     cpe-fw: cmd refused <kind>[ <field>]: "<line>"
 *     cpe-fw: watchdog: no valid command for <us> us: ramping down at <decel> mrad/s^2
 *     cpe-fw: stopped: zero current
 * The synthetic encoders do not follow the commands, and the stream's current fields stay the
 * sine; check_commands.py checks the answers.
 *
 * This targets QEMU only: its UART model ignores baud rate and clocks, and a line is written as
 * fast as the host reads the pseudo-terminal, paced to 1 kHz by the SysTick timer.
 */
#include <stdint.h>

#include "cpe_cmd.h"
#include "cpe_drive.h"
#include "cpe_wire.h"

#define REG(addr) (*(volatile uint32_t *)(addr))

/* Stellaris UART0 (a PL011). */
#define UART0_DR REG(0x4000C000u)
#define UART0_FR REG(0x4000C018u)
#define UART0_IBRD REG(0x4000C024u)
#define UART0_FBRD REG(0x4000C028u)
#define UART0_LCRH REG(0x4000C02Cu)
#define UART0_CTL REG(0x4000C030u)
#define UART_FR_TXFF (1u << 5)
#define UART_FR_RXFE (1u << 4)

/* System control: run-mode clock gating, as real silicon needs before touching UART0. */
#define SYSCTL_RCGC1 REG(0x400FE104u)
#define SYSCTL_RCGC2 REG(0x400FE108u)

/* SysTick: a 1 kHz interrupt wakes the core from WFI, so QEMU idles between samples. */
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define SYST_CSR_ENABLE (1u << 0)
#define SYST_CSR_TICKINT (1u << 1)
#define SYST_CSR_CLKSOURCE_CPU (1u << 2)

/* QEMU derives the core clock from RCC as 200 MHz / (SYSDIV + 1); RCC's reset value has
 * SYSDIV = 15, so 12.5 MHz. */
#define CPU_HZ 12500000u
#define SAMPLE_HZ 1000u

#define SEQ0 (0xFFFFFFFFu - 2999u)
#define T0_US (0xFFFFFFFFu - 2499999u)
#define ENC_STEP 7u
#define ENC_HALF_PERIOD 2000u
#define STATUS_EVERY 1000u

static void uart_init(void)
{
    SYSCTL_RCGC1 |= 1u; /* UART0 */
    SYSCTL_RCGC2 |= 1u; /* GPIOA (PA0/PA1 are U0Rx/U0Tx) */
    UART0_CTL = 0;
    UART0_IBRD = 6;     /* 115200 baud at 12.5 MHz; QEMU's model ignores it */
    UART0_FBRD = 50;
    UART0_LCRH = 0x70u; /* 8 data bits, FIFOs on */
    UART0_CTL = (1u << 0) | (1u << 8) | (1u << 9); /* UARTEN, TXE, RXE */
}

static void uart_write(const char *p, uint32_t n)
{
    while (n-- > 0u) {
        while (UART0_FR & UART_FR_TXFF) {
        }
        UART0_DR = (uint8_t)*p++;
    }
}

static void uart_puts(const char *s)
{
    while (*s != '\0') {
        uart_write(s++, 1);
    }
}

static void uart_put_u32(uint32_t v)
{
    char d[10];
    uint32_t n = 0;
    do {
        d[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0u);
    while (n > 0u) {
        uart_write(&d[--n], 1);
    }
}

static void uart_put_i32(int32_t v)
{
    if (v < 0) {
        uart_puts("-");
        uart_put_u32(0u - cpe_count_from_i32(v));
    } else {
        uart_put_u32(cpe_count_from_i32(v));
    }
}

/* The reference robot's speed loop, as in firmware/mbed/pins.h (and cpe_sim::speed_loop's
 * default). */
static const cpe_drive_params_t drive_params = {
    4096,     /* counts_per_rev */
    20000,    /* max_speed_mrad_s */
    20000,    /* max_accel_mrad_s2 */
    40000,    /* max_decel_mrad_s2 */
    3000,     /* max_current_ma */
    500000u,  /* timeout_us */
    666667,   /* kp_ua_per_rad_s */
    10000000, /* ki_ua_per_rad */
    3333,     /* kv_ua_per_rad_s */
    23333,    /* ka_ua_per_rad_s2 */
    83333,    /* coulomb_ua */
    10,       /* speed_window */
};

/* One firmware text line: "cpe-fw: " + text + "\r\n". */
static void fw_line(const char *text, uint32_t n)
{
    uart_puts("cpe-fw: ");
    uart_write(text, n);
    uart_puts("\r\n");
}

/* Read every byte the host has sent; act on and answer each complete line. */
static void poll_commands(cpe_cmd_reader_t *r, cpe_drive_t *d, uint32_t now_us)
{
    char report[CPE_CMD_REPORT_MAX];
    while ((UART0_FR & UART_FR_RXFE) == 0u) {
        cpe_cmd_t cmd;
        cpe_cmd_status_t st = cpe_cmd_reader_feed(r, (uint8_t)(UART0_DR & 0xFFu),
                                                  drive_params.max_speed_mrad_s, &cmd);
        uint32_t n;
        if (st == CPE_CMD_WHEELS) {
            st = cpe_drive_wheels(d, &cmd, now_us);
        } else if (st == CPE_CMD_STOP) {
            cpe_drive_stop(d);
        }
        n = (uint32_t)cpe_cmd_report(report, sizeof report, st, &cmd, r->line, r->len);
        if (n > 0u) {
            fw_line(report, n);
        }
    }
}

/* 1000 * sin(2 pi k / 64) for k = 0..16; the other quadrants by symmetry. */
static const int16_t quarter_sine[17] = {
    0, 98, 195, 290, 383, 471, 556, 634, 707, 773, 831, 882, 924, 957, 981, 995, 1000,
};

static int32_t sine64(uint32_t k)
{
    uint32_t i = k % 16u;
    switch ((k / 16u) % 4u) {
    case 0:
        return quarter_sine[i];
    case 1:
        return quarter_sine[16u - i];
    case 2:
        return -quarter_sine[i];
    default:
        return -quarter_sine[16u - i];
    }
}

/* Deterministic noise in -16..15 mA (a 32-bit LCG, top bits). */
static int32_t noise(uint32_t *state)
{
    *state = *state * 1664525u + 1013904223u;
    return (int32_t)(*state >> 27) - 16;
}

static volatile uint32_t ticks;

void SysTick_Handler(void);
void SysTick_Handler(void)
{
    ticks++;
}

/* Sleep until sample `n` (counting from 0) is due, i.e. until tick n+1. Interrupts are masked
 * around the check so that a tick between the check and WFI still wakes it (WFI wakes on a
 * pending interrupt even when masked). After a stall (the host stopped reading the pty) the
 * loop catches up with a burst instead of skipping samples. */
static void wait_for_tick(uint32_t n)
{
    for (;;) {
        __asm volatile("cpsid i" ::: "memory");
        if (ticks != n) {
            break;
        }
        __asm volatile("wfi");
        __asm volatile("cpsie i" ::: "memory");
    }
    __asm volatile("cpsie i" ::: "memory");
}

int main(void)
{
    cpe_counter16_t enc_l, enc_r;
    uint16_t raw_l = 0xFFF0u, raw_r = 0x0010u;
    uint32_t rng = 1u;
    uint32_t n;
    char line[CPE_WIRE_MAX_LINE];
    cpe_cmd_reader_t reader;
    cpe_drive_t drive;
    int bad_params;

    uart_init();
    cpe_counter16_init(&enc_l, raw_l, INT32_MAX - 6999);
    cpe_counter16_init(&enc_r, raw_r, INT32_MIN + 6999);
    cpe_cmd_reader_init(&reader);
    bad_params = cpe_drive_init(&drive, &drive_params, T0_US, cpe_count_to_i32(enc_l.count),
                                cpe_count_to_i32(enc_r.count));

    SYST_RVR = CPU_HZ / SAMPLE_HZ - 1u;
    SYST_CVR = 0;
    SYST_CSR = SYST_CSR_ENABLE | SYST_CSR_TICKINT | SYST_CSR_CLKSOURCE_CPU;

    uart_puts("cpe-qemu: boot, QEMU lm3s6965evb (Cortex-M3), synthetic CPE1 stream at 1 kHz\r\n");
    uart_puts("cpe-qemu: wraps: enc_l/enc_r at sample ~1000, t_us at 2500, seq at 3000\r\n");
    uart_puts("cpe-qemu: commands: $CMD1,<seq>,<wl_mrad_s>,<wr_mrad_s>*CS | $STOP*CS, limit ");
    uart_put_i32(drive_params.max_speed_mrad_s);
    uart_puts(" mrad/s, timeout ");
    uart_put_u32(drive_params.timeout_us);
    uart_puts(" us\r\n");
    if (bad_params != 0) {
        uart_puts("cpe-qemu: ERROR: speed loop parameter out of range\r\n");
    }

    for (n = 0;; n++) {
        cpe_sample_t s;
        cpe_drive_out_t out;
        uint32_t len;
        uint16_t step = (n / ENC_HALF_PERIOD) % 2u == 0u ? ENC_STEP : (uint16_t)(0x10000u - ENC_STEP);

        wait_for_tick(n);
        raw_l = (uint16_t)(raw_l + step);
        raw_r = (uint16_t)(raw_r - step);

        s.seq = SEQ0 + n;
        s.t_us = T0_US + n * 1000u;
        s.enc_l = cpe_counter16_update(&enc_l, raw_l);
        s.enc_r = cpe_counter16_update(&enc_r, raw_r);
        s.iref_l_ma = sine64(n / 32u) * 3 / 2;
        s.iref_r_ma = sine64(n / 32u + 48u) * 3 / 2;
        s.i_l_ma = s.iref_l_ma + noise(&rng);
        s.i_r_ma = s.iref_r_ma + noise(&rng);

        out = cpe_drive_step(&drive, s.enc_l, s.enc_r, s.t_us);

        len = (uint32_t)cpe_wire_encode(&s, line, sizeof line);
        uart_write(line, len);

        if ((out.events & CPE_DRIVE_EV_TIMEOUT) != 0u) {
            uart_puts("cpe-fw: watchdog: no valid command for ");
            uart_put_u32(out.timeout_after_us);
            uart_puts(" us: ramping down at ");
            uart_put_i32(drive_params.max_decel_mrad_s2);
            uart_puts(" mrad/s^2\r\n");
        }
        if ((out.events & CPE_DRIVE_EV_STOPPED) != 0u) {
            uart_puts("cpe-fw: stopped: zero current\r\n");
        }
        poll_commands(&reader, &drive, s.t_us);

        if ((n + 1u) % STATUS_EVERY == 0u) {
            uart_puts("cpe-qemu: status samples=");
            uart_put_u32(n + 1u);
            uart_puts(" seq=");
            uart_put_u32(s.seq);
            uart_puts(" enc_l=");
            uart_put_i32(s.enc_l);
            uart_puts(" enc_r=");
            uart_put_i32(s.enc_r);
            uart_puts("\r\n");
        }
    }
}
