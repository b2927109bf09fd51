/* cpe_drive: see cpe_drive.h. C99, freestanding. Every division below is of int64_t or
 * uint64_t, which C99 truncates toward zero, as the Rust reference does. */
#include "cpe_drive.h"

/* 2 pi 1e12: prad per revolution, rounded. */
#define TAU_PRAD INT64_C(6283185307180)
/* Counts one step may move either way (a bigger jump is a glitch, taken as this), and the
 * counts a window may span. */
#define MAX_STEP_COUNTS (INT64_C(1) << 16)
#define MAX_WINDOW_COUNTS (INT64_C(1) << 20)
/* The angle error is kept within +-100 rad, in prad. */
#define MAX_ANGLE_ERR_PRAD (INT64_C(100) * INT64_C(1000000000000))
#define MICRO INT64_C(1000000)
#define RING (CPE_DRIVE_WINDOW_MAX + 1)

static int64_t clamp64(int64_t v, int64_t lo, int64_t hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

static int64_t sign64(int64_t v)
{
    return (v > 0) - (v < 0);
}

static int64_t abs64(int64_t v)
{
    return v < 0 ? -v : v;
}

/* The two's-complement difference a - b of two wrapping 32-bit values, as a signed number
 * (by arithmetic: converting an out-of-range value to int32_t is implementation-defined). */
static int64_t wrap_diff(uint32_t a, uint32_t b)
{
    uint32_t d = a - b;
    return d <= 0x7FFFFFFFu ? (int64_t)d : (int64_t)d - (INT64_C(1) << 32);
}

static int in_range(int64_t v, int64_t lo, int64_t hi)
{
    return v >= lo && v <= hi;
}

int cpe_drive_params_check(const cpe_drive_params_t *p)
{
    const int64_t g = INT64_C(1000000000);
    if (!in_range(p->counts_per_rev, 1, 65536)) {
        return 1;
    }
    if (!in_range(p->max_speed_mrad_s, 1, CPE_CMD_WIRE_MAX_MRAD_S)) {
        return 2;
    }
    if (!in_range(p->max_accel_mrad_s2, 1, 10000000)) {
        return 3;
    }
    if (!in_range(p->max_decel_mrad_s2, 1, 10000000)) {
        return 4;
    }
    if (!in_range(p->max_current_ma, 0, 100000)) {
        return 5;
    }
    if (!in_range(p->timeout_us, 1, 60000000)) {
        return 6;
    }
    if (!in_range(p->kp_ua_per_rad_s, 0, g)) {
        return 7;
    }
    if (!in_range(p->ki_ua_per_rad, 0, g)) {
        return 8;
    }
    if (!in_range(p->kv_ua_per_rad_s, 0, g)) {
        return 9;
    }
    if (!in_range(p->ka_ua_per_rad_s2, 0, g)) {
        return 10;
    }
    if (!in_range(p->coulomb_ua, 0, g)) {
        return 11;
    }
    if (!in_range(p->speed_window, 1, CPE_DRIVE_WINDOW_MAX)) {
        return 12;
    }
    return 0;
}

static void zero_wheel(cpe_drive_wheel_t *w)
{
    w->target_urad_s = 0;
    w->ref_urad_s = 0;
    w->angle_err = 0;
}

int cpe_drive_init(cpe_drive_t *d, const cpe_drive_params_t *p, uint32_t now_us, int32_t enc_l,
                   int32_t enc_r)
{
    int k, i;
    d->params = *p;
    d->mode = (uint8_t)CPE_DRIVE_IDLE;
    d->head = 0;
    d->filled = 1;
    d->last_step_us = now_us;
    d->last_cmd_us = now_us;
    d->last_seq = 0;
    for (i = 0; i < RING; i++) {
        d->hist_t_us[i] = 0;
    }
    d->hist_t_us[0] = now_us;
    for (k = 0; k < 2; k++) {
        cpe_drive_wheel_t *w = &d->wheel[k];
        int32_t enc = k == 0 ? enc_l : enc_r;
        for (i = 0; i < RING; i++) {
            w->hist_counts[i] = 0;
        }
        w->last_count = enc;
        w->hist_counts[0] = (uint32_t)enc;
        zero_wheel(w);
    }
    return cpe_drive_params_check(p);
}

int cpe_seq_newer(uint32_t seq, uint32_t last)
{
    return seq - last - 1u < 0x7FFFFFFFu;
}

static uint32_t abs32(int32_t v)
{
    return v < 0 ? 0u - (uint32_t)v : (uint32_t)v;
}

cpe_cmd_status_t cpe_drive_wheels(cpe_drive_t *d, const cpe_cmd_t *cmd, uint32_t now_us)
{
    uint32_t lim = (uint32_t)d->params.max_speed_mrad_s;
    if (abs32(cmd->wl_mrad_s) > lim || abs32(cmd->wr_mrad_s) > lim) {
        return CPE_CMD_OVER_LIMIT;
    }
    if (d->mode == CPE_DRIVE_RUNNING && !cpe_seq_newer(cmd->seq, d->last_seq)) {
        return CPE_CMD_STALE;
    }
    d->wheel[0].target_urad_s = (int64_t)cmd->wl_mrad_s * 1000;
    d->wheel[1].target_urad_s = (int64_t)cmd->wr_mrad_s * 1000;
    d->last_cmd_us = now_us;
    d->last_seq = cmd->seq;
    d->mode = (uint8_t)CPE_DRIVE_RUNNING;
    return CPE_CMD_WHEELS;
}

void cpe_drive_stop(cpe_drive_t *d)
{
    if (d->mode == CPE_DRIVE_RUNNING) {
        d->mode = (uint8_t)CPE_DRIVE_STOPPING;
        d->wheel[0].target_urad_s = 0;
        d->wheel[1].target_urad_s = 0;
    }
}

void cpe_drive_release(cpe_drive_t *d)
{
    d->mode = (uint8_t)CPE_DRIVE_IDLE;
    zero_wheel(&d->wheel[0]);
    zero_wheel(&d->wheel[1]);
}

/* `ref` moved toward `target` over dt_us: at most the acceleration limit while its magnitude
 * grows, the deceleration limit while it shrinks, and never across 0 in one step. */
static int64_t ramp(int64_t ref, int64_t target, uint32_t dt_us, const cpe_drive_params_t *p)
{
    int growing;
    int64_t step;
    if (ref == target) {
        return ref;
    }
    growing = (ref >= 0 && target > ref) || (ref <= 0 && target < ref);
    /* mrad/s^2 x us / 1000 = urad/s */
    step = (int64_t)(growing ? p->max_accel_mrad_s2 : p->max_decel_mrad_s2) * (int64_t)dt_us / 1000;
    if (growing) {
        if (target > ref) {
            return ref + step < target ? ref + step : target;
        }
        return ref - step > target ? ref - step : target;
    }
    if (ref > 0) {
        int64_t floor_v = target > 0 ? target : 0;
        return ref - step > floor_v ? ref - step : floor_v;
    }
    {
        int64_t ceil_v = target < 0 ? target : 0;
        return ref + step < ceil_v ? ref + step : ceil_v;
    }
}

/* The integral term of an angle error, uA. */
static int64_t integral_ua(int64_t angle_err, const cpe_drive_params_t *p)
{
    int64_t urad = angle_err / ((int64_t)p->counts_per_rev * MICRO);
    return (int64_t)p->ki_ua_per_rad * urad / MICRO;
}

/* One wheel's PI step; returns the current reference, mA. */
static int32_t pi(cpe_drive_wheel_t *w, const cpe_drive_params_t *p, int64_t old_ref,
                  int64_t step_counts, int64_t omega_urad_s, uint32_t dt_us)
{
    const int64_t cpr = (int64_t)p->counts_per_rev;
    const int64_t max_ua = (int64_t)p->max_current_ma * 1000;
    const int64_t max_err = MAX_ANGLE_ERR_PRAD * cpr;
    /* The reference angle over the last interval (the reference that held during it) less
     * the angle the encoder saw, both in prad x counts_per_rev. */
    int64_t inc = old_ref * (int64_t)dt_us * cpr - step_counts * TAU_PRAD;
    int64_t e_old = w->angle_err;
    int64_t e = clamp64(e_old + inc, -max_err, max_err);
    int64_t i_ua = integral_ua(e, p);
    int64_t ref = w->ref_urad_s;
    int64_t p_ua, ff_ua, u_ua;
    if (abs64(i_ua) > max_ua) {
        /* Clamped integrator: hold the angle error where the integral term is at the limit. */
        int64_t bound_urad = max_ua * MICRO / (int64_t)p->ki_ua_per_rad;
        e = sign64(e) * bound_urad * cpr * MICRO;
        i_ua = integral_ua(e, p);
    }
    p_ua = (int64_t)p->kp_ua_per_rad_s * (ref - omega_urad_s) / MICRO;
    ff_ua = (int64_t)p->kv_ua_per_rad_s * ref / MICRO + (int64_t)p->coulomb_ua * sign64(ref);
    if (dt_us > 0u) {
        ff_ua += (int64_t)p->ka_ua_per_rad_s2 * (ref - old_ref) / (int64_t)dt_us;
    }
    u_ua = ff_ua + p_ua + i_ua;
    if (abs64(u_ua) > max_ua && e != e_old && sign64(e - e_old) == sign64(u_ua)) {
        /* Conditional integration: the output is saturated, do not wind further into it. */
        e = e_old;
        u_ua = ff_ua + p_ua + integral_ua(e, p);
    }
    w->angle_err = e;
    u_ua = clamp64(u_ua, -max_ua, max_ua);
    /* Whole mA, half away from zero; |u| <= 1e8 uA. */
    return (int32_t)((u_ua >= 0 ? u_ua + 500 : u_ua - 500) / 1000);
}

cpe_drive_out_t cpe_drive_step(cpe_drive_t *d, int32_t enc_l, int32_t enc_r, uint32_t now_us)
{
    const cpe_drive_params_t *p = &d->params;
    cpe_drive_out_t out;
    uint32_t dt_us = now_us - d->last_step_us;
    uint32_t window_us;
    unsigned oldest, k;
    int64_t step_counts[2], old_ref[2];
    int32_t iref[2] = {0, 0};

    if (dt_us > CPE_DRIVE_MAX_DT_US) {
        dt_us = CPE_DRIVE_MAX_DT_US;
    }
    d->last_step_us = now_us;
    out.events = 0;
    out.timeout_after_us = 0;

    d->head = (uint8_t)((d->head + 1u) % RING);
    d->hist_t_us[d->head] = now_us;
    if (d->filled < p->speed_window + 1u) {
        d->filled++;
    }
    oldest = (d->head + RING - (d->filled - 1u)) % RING;
    window_us = d->hist_t_us[d->head] - d->hist_t_us[oldest];

    for (k = 0; k < 2; k++) {
        cpe_drive_wheel_t *w = &d->wheel[k];
        int32_t enc = k == 0 ? enc_l : enc_r;
        w->hist_counts[d->head] = (uint32_t)enc;
        step_counts[k] = clamp64(wrap_diff((uint32_t)enc, (uint32_t)w->last_count),
                                 -MAX_STEP_COUNTS, MAX_STEP_COUNTS);
        w->last_count = enc;
    }

    if (d->mode == CPE_DRIVE_RUNNING) {
        uint32_t since = now_us - d->last_cmd_us;
        if (since >= p->timeout_us) {
            d->mode = (uint8_t)CPE_DRIVE_STOPPING;
            out.events |= CPE_DRIVE_EV_TIMEOUT;
            out.timeout_after_us = since;
            d->wheel[0].target_urad_s = 0;
            d->wheel[1].target_urad_s = 0;
        }
    }

    for (k = 0; k < 2; k++) {
        cpe_drive_wheel_t *w = &d->wheel[k];
        old_ref[k] = w->ref_urad_s;
        w->ref_urad_s = ramp(w->ref_urad_s, w->target_urad_s, dt_us, p);
    }

    if (d->mode == CPE_DRIVE_STOPPING && d->wheel[0].ref_urad_s == 0 && d->wheel[1].ref_urad_s == 0) {
        d->mode = (uint8_t)CPE_DRIVE_IDLE;
        out.events |= CPE_DRIVE_EV_STOPPED;
    }

    if (d->mode == CPE_DRIVE_IDLE) {
        zero_wheel(&d->wheel[0]);
        zero_wheel(&d->wheel[1]);
    } else {
        for (k = 0; k < 2; k++) {
            cpe_drive_wheel_t *w = &d->wheel[k];
            int64_t window_counts =
                clamp64(wrap_diff(w->hist_counts[d->head], w->hist_counts[oldest]),
                        -MAX_WINDOW_COUNTS, MAX_WINDOW_COUNTS);
            int64_t omega = 0;
            if (window_us != 0u) {
                omega = clamp64(window_counts * TAU_PRAD /
                                    ((int64_t)p->counts_per_rev * (int64_t)window_us),
                                -(int64_t)INT32_MAX, (int64_t)INT32_MAX);
            }
            iref[k] = pi(w, p, old_ref[k], step_counts[k], omega, dt_us);
        }
    }

    out.iref_l_ma = iref[0];
    out.iref_r_ma = iref[1];
    out.ref_l_urad_s = (int32_t)d->wheel[0].ref_urad_s;
    out.ref_r_urad_s = (int32_t)d->wheel[1].ref_urad_s;
    out.mode = d->mode;
    return out;
}
