/*
 * cpe_drive: the firmware's wheel-speed loop and command watchdog, as portable C99 on integers
 * (the LPC1768's Cortex-M3 has no FPU). It sits on top of the current loop: speed commands in,
 * a current reference in mA per wheel out.
 *
 * Plain math, no clock: every function takes the time as `now_us`, the wrapping microsecond
 * ticker. The reference is the Rust model cpe_sim::speed_loop; the host-side tests in
 * tests/drive.rs hold this one to it step for step (the same integers out).
 *
 *   cpe_drive_wheels()  a decoded $CMD1 (cpe_cmd.h) at now_us: refused over the speed limit
 *                       (OVER_LIMIT) or, while driving, with a seq not newer than the last
 *                       (STALE); else its speeds become the targets and the watchdog is fed.
 *   cpe_drive_stop()    a $STOP: both targets 0, ramped down at the deceleration limit.
 *   cpe_drive_step()    once per sample: the watchdog (no taken command for timeout_us ->
 *                       stopping), the ramps (accel limit while a reference grows, decel while
 *                       it shrinks), then per wheel the PI:
 *                         i = coulomb*sign(ref) + kv*ref + ka*dref/dt      (feed-forward)
 *                           + kp*(ref - speed over the window)
 *                           + ki*(angle error = the integral of the speed error, exact in counts)
 *                       clamped to +-max_current_ma. Anti-windup: the integral term alone is
 *                       clamped to the current limit, and the integral does not grow further
 *                       into a saturated output. Once a stop has ramped both references to 0:
 *                       idle, zero current, the wheels free.
 *   cpe_drive_release() idle at once (the bring-up commands take the motors over).
 *
 * Freestanding: no allocation, no printf, only <stdint.h>/<stddef.h>; 64-bit integer
 * arithmetic (libgcc's helpers on the Cortex-M3). Reentrant; no global state.
 */
#ifndef CPE_DRIVE_H
#define CPE_DRIVE_H

#include <stddef.h>
#include <stdint.h>

#include "cpe_cmd.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The longest speed window, samples. */
#define CPE_DRIVE_WINDOW_MAX 16
/* A step's dt is taken as at most this, us. */
#define CPE_DRIVE_MAX_DT_US 20000u

/* The firmware's limits and gains; the ranges are checked by cpe_drive_params_check, and the
 * arithmetic cannot overflow within them. */
typedef struct {
    uint32_t counts_per_rev;   /* encoder counts (x4) per wheel revolution, 1..65536 */
    int32_t max_speed_mrad_s;  /* $CMD1 speeds beyond this are refused, 1..CPE_CMD_WIRE_MAX_MRAD_S */
    int32_t max_accel_mrad_s2; /* ramp limit while a reference speed grows, 1..1e7 */
    int32_t max_decel_mrad_s2; /* ramp limit while it shrinks (stop, watchdog), 1..1e7 */
    int32_t max_current_ma;    /* the current reference is clamped to +- this, 0..100000 */
    uint32_t timeout_us;       /* no taken command for this long: stop, 1..60e6 */
    int32_t kp_ua_per_rad_s;   /* uA per rad/s of speed error, 0..1e9 */
    int32_t ki_ua_per_rad;     /* uA per rad of angle error, 0..1e9 */
    int32_t kv_ua_per_rad_s;   /* feed-forward, uA per rad/s of reference speed, 0..1e9 */
    int32_t ka_ua_per_rad_s2;  /* feed-forward, uA per rad/s^2 of reference acceleration, 0..1e9 */
    int32_t coulomb_ua;        /* feed-forward, uA in the reference's direction, 0..1e9 */
    uint8_t speed_window;      /* samples the measured speed spans, 1..CPE_DRIVE_WINDOW_MAX */
} cpe_drive_params_t;

/* 0 if every parameter is in range, else the 1-based position of the first one that is not
 * (in the order of cpe_drive_params_t). */
int cpe_drive_params_check(const cpe_drive_params_t *p);

typedef enum {
    CPE_DRIVE_IDLE = 0, /* no command: zero current, the wheels free */
    CPE_DRIVE_RUNNING,  /* driving toward the last taken command */
    CPE_DRIVE_STOPPING  /* ramping both references to 0, then idle */
} cpe_drive_mode_t;

/* cpe_drive_out_t.events */
#define CPE_DRIVE_EV_TIMEOUT 1u /* the watchdog fired in this step */
#define CPE_DRIVE_EV_STOPPED 2u /* a stop finished in this step: now idle */

typedef struct {
    int32_t last_count;                            /* encoder count at the last step */
    uint32_t hist_counts[CPE_DRIVE_WINDOW_MAX + 1]; /* counts at the window's samples */
    int64_t target_urad_s;
    int64_t ref_urad_s;
    int64_t angle_err; /* integral of (reference - measured speed), prad x counts_per_rev */
} cpe_drive_wheel_t;

typedef struct {
    cpe_drive_params_t params;
    uint8_t mode; /* cpe_drive_mode_t */
    uint8_t head; /* newest sample in the window ring */
    uint8_t filled; /* valid samples in the ring, 1..speed_window + 1 */
    uint32_t last_step_us;
    uint32_t last_cmd_us;
    uint32_t last_seq;
    uint32_t hist_t_us[CPE_DRIVE_WINDOW_MAX + 1];
    cpe_drive_wheel_t wheel[2]; /* [0] left, [1] right */
} cpe_drive_t;

typedef struct {
    int32_t iref_l_ma;    /* left current reference, mA, forward torque positive */
    int32_t iref_r_ma;    /* right current reference, mA */
    int32_t ref_l_urad_s; /* left reference speed after the ramp, urad/s */
    int32_t ref_r_urad_s; /* right reference speed after the ramp, urad/s */
    uint32_t timeout_after_us; /* with CPE_DRIVE_EV_TIMEOUT: time since the last taken command */
    uint8_t mode;         /* cpe_drive_mode_t after this step */
    uint8_t events;       /* CPE_DRIVE_EV_* */
} cpe_drive_out_t;

/* Idle, with the first sample: counts enc_l, enc_r at now_us. Returns cpe_drive_params_check(p):
 * non-zero means the parameters are out of range, and the loop must not be used. */
int cpe_drive_init(cpe_drive_t *d, const cpe_drive_params_t *p, uint32_t now_us, int32_t enc_l,
                   int32_t enc_r);

/* A decoded $CMD1 at now_us. Returns CPE_CMD_WHEELS if taken, else CPE_CMD_OVER_LIMIT or
 * CPE_CMD_STALE (and nothing changes). */
cpe_cmd_status_t cpe_drive_wheels(cpe_drive_t *d, const cpe_cmd_t *cmd, uint32_t now_us);

/* A $STOP: while driving, ramp both wheels down (then idle); otherwise nothing to do. */
void cpe_drive_stop(cpe_drive_t *d);

/* Idle at once, without a ramp. */
void cpe_drive_release(cpe_drive_t *d);

/* One sample period: the encoder counts at now_us in, the current references out. */
cpe_drive_out_t cpe_drive_step(cpe_drive_t *d, int32_t enc_l, int32_t enc_r, uint32_t now_us);

/* Whether seq is newer than last: (seq - last) mod 2^32 in 1 .. 2^31 - 1. */
int cpe_seq_newer(uint32_t seq, uint32_t last);

#ifdef __cplusplus
}
#endif

#endif /* CPE_DRIVE_H */
