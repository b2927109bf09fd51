// cpe firmware for the mbed LPC1768 (Mbed OS 6): samples both wheels' encoders and motor
// currents at 1 kHz, runs one PI current loop per motor, and streams one CPE1 wire line per
// sample to the host. The host may drive the wheels with $CMD1 (wheel speeds) and $STOP lines:
// a wheel-speed PI per wheel (cpe_drive.c) then sets the current references, with its own
// limits and its own 500 ms watchdog. Pins, signs, scaling and gains: pins.h. Wiring and
// checks: README.md.
//
// Who runs what:
//   * GPIO interrupt (EINT3), highest priority: x4 quadrature decoding, one call per edge.
//   * Ticker interrupt (the us ticker's TIMER3) every 1 ms: read encoders and currents, step
//     the speed loop and watchdog (cpe_drive_step), run the current loops, set the PWM, push
//     one sample into a ring. No formatting, no I/O, no locks.
//   * main thread: drain the ring, format lines with the C core (cpe_wire_encode), write them
//     through BufferedSerial; read host lines (cpe_cmd_reader_feed): $CMD1/$STOP go to the
//     speed loop inside a critical section, I/D/S/? are the bring-up commands; report every
//     refused line; print boot, status and watchdog text.
//
// Every text line starts with "cpe-fw: ", never with '$', so the host logs it as firmware text.
// If the serial link falls behind, the ring fills and samples are dropped in the interrupt:
// seq still advances, so the host sees the gap, and the status line counts them.

#include "mbed.h"
#include "hal/analogin_api.h"
#include "hal/us_ticker_api.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cinttypes>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <initializer_list>

#include "cpe_cmd.h"
#include "cpe_drive.h"
#include "cpe_wire.h"
#include "pins.h"

using namespace std::chrono_literals;

namespace {

using namespace cpe;

BufferedSerial serial(SERIAL_TX, SERIAL_RX, SERIAL_BAUD);

float clamp(float v, float limit)
{
    return v > limit ? limit : (v < -limit ? -limit : v);
}

int32_t round_to_i32(float v)
{
    return static_cast<int32_t>(v >= 0.0f ? v + 0.5f : v - 0.5f);
}

// A plain load the compiler cannot cache or tear: the counters are written by a higher
// priority interrupt, and a 32-bit aligned load is atomic on the Cortex-M3.
uint32_t load(const uint32_t &v)
{
    return *static_cast<const volatile uint32_t *>(&v);
}

class Encoder {
public:
    Encoder(PinName a, PinName b, int sign) : a_(a, ENC_PULL), b_(b, ENC_PULL), sign_(sign) {}

    void start()
    {
        cpe_quad_init(&q_, static_cast<unsigned>(a_.read()), static_cast<unsigned>(b_.read()));
        a_.rise(callback(this, &Encoder::edge));
        a_.fall(callback(this, &Encoder::edge));
        b_.rise(callback(this, &Encoder::edge));
        b_.fall(callback(this, &Encoder::edge));
    }

    // Cumulative wheel count, forward positive, wrapping at 2^32.
    uint32_t count() const
    {
        uint32_t c = load(q_.count);
        return sign_ > 0 ? c : 0u - c;
    }

    uint32_t errors() const { return load(q_.errors); }

private:
    // Decode from the levels read now rather than from which edge fired: mbed's EINT3 handler
    // reports all pending rises before all falls, so the event order is not the edge order.
    void edge() { cpe_quad_edge(&q_, static_cast<unsigned>(a_.read()), static_cast<unsigned>(b_.read())); }

    InterruptIn a_;
    InterruptIn b_;
    int sign_;
    cpe_quad_t q_{};
};

// The ADC through the HAL, not AnalogIn: AnalogIn::read locks a mutex, which Mbed OS forbids
// in interrupt context (MUTEX_LOCK_FAILED). The HAL call is the same conversion (median of
// three) without the lock; after boot only the ticker interrupt touches the ADC.
class CurrentSensor {
public:
    CurrentSensor(PinName pin, int sign) : pin_(pin), sign_(sign) {}

    void init() { analogin_init(&adc_, pin_); }

    // Average readings taken with the motor driver disabled: the sensor's zero-current output.
    void calibrate()
    {
        constexpr int n = 1024;
        uint32_t sum = 0;
        for (int k = 0; k < n; k++) {
            sum += analogin_read_u16(&adc_);
        }
        zero_ = static_cast<int32_t>((sum + n / 2) / n);
    }

    int32_t zero() const { return zero_; }

    // Current in mA, positive when it drives the wheel forward.
    float read_ma()
    {
        int32_t raw = analogin_read_u16(&adc_);
        return static_cast<float>(sign_ * (raw - zero_)) * MA_PER_COUNT;
    }

private:
    PinName pin_;
    int sign_;
    analogin_t adc_{};
    int32_t zero_ = 32768;
};

class Motor {
public:
    Motor(PinName pwm, PinName dir, int sign) : pwm_(pwm), dir_(dir, 0), sign_(sign) {}

    void period_us(int us) { pwm_.period_us(us); }

    // duty in [-1, 1], positive drives the wheel forward.
    void set(float duty)
    {
        float u = clamp(duty * static_cast<float>(sign_), DUTY_MAX);
        dir_ = u >= 0.0f ? 1 : 0;
        pwm_.write(u >= 0.0f ? u : -u);
    }

private:
    PwmOut pwm_;
    DigitalOut dir_;
    int sign_;
};

class CurrentLoop {
public:
    // Duty for the next period. The integrator is clamped to the duty range (anti-windup).
    float step(float iref_ma, float i_ma)
    {
        float e = iref_ma - i_ma;
        integral_ = clamp(integral_ + CURRENT_KI * e * SAMPLE_DT_S, DUTY_MAX);
        return clamp(CURRENT_KP * e + integral_, DUTY_MAX);
    }

    void reset() { integral_ = 0.0f; }

private:
    float integral_ = 0.0f;
};

// Single producer (ticker interrupt), single consumer (main thread), lock-free.
template <uint32_t N>
class SampleRing {
    static_assert((N & (N - 1)) == 0, "N must be a power of two");

public:
    bool push(const cpe_sample_t &s)
    {
        uint32_t head = head_.load(std::memory_order_relaxed);
        if (head - tail_.load(std::memory_order_acquire) == N) {
            return false;
        }
        buf_[head % N] = s;
        head_.store(head + 1, std::memory_order_release);
        return true;
    }

    bool pop(cpe_sample_t &s)
    {
        uint32_t tail = tail_.load(std::memory_order_relaxed);
        if (tail == head_.load(std::memory_order_acquire)) {
            return false;
        }
        s = buf_[tail % N];
        tail_.store(tail + 1, std::memory_order_release);
        return true;
    }

private:
    std::array<cpe_sample_t, N> buf_{};
    std::atomic<uint32_t> head_{0};
    std::atomic<uint32_t> tail_{0};
};

// What the host asked for. Written by the main thread inside a critical section, read by the
// ticker interrupt, which therefore always sees a consistent triple.
//   Current: I, S (and the boot state): the current references l, r.
//   Duty:    D: open-loop duty.
//   Speed:   $CMD1/$STOP: the speed loop's current references (zero once it is idle).
enum class Mode : uint8_t { Current, Duty, Speed };
struct Command {
    Mode mode;
    int32_t l;  // mA (Current) or per mille duty (Duty), forward positive; unused in Speed
    int32_t r;
};

constexpr cpe_drive_params_t DRIVE_PARAMS = {
    ENC_COUNTS_PER_REV,    SPEED_LIMIT_MRAD_S,    SPEED_ACCEL_MRAD_S2,    SPEED_DECEL_MRAD_S2,
    SPEED_CURRENT_LIMIT_MA, SPEED_TIMEOUT_US,     SPEED_KP_UA_PER_RAD_S,  SPEED_KI_UA_PER_RAD,
    SPEED_KV_UA_PER_RAD_S, SPEED_KA_UA_PER_RAD_S2, SPEED_COULOMB_UA,      SPEED_WINDOW_SAMPLES,
};
static_assert(SPEED_CURRENT_LIMIT_MA <= IREF_LIMIT_MA, "the speed loop stays within the current limit");

Encoder enc_l(ENC_L_A, ENC_L_B, ENC_L_SIGN);
Encoder enc_r(ENC_R_A, ENC_R_B, ENC_R_SIGN);
CurrentSensor cur_l(CURRENT_L, CURRENT_L_SIGN);
CurrentSensor cur_r(CURRENT_R, CURRENT_R_SIGN);
Motor motor_l(MOTOR_L_PWM, MOTOR_L_DIR, MOTOR_L_SIGN);
Motor motor_r(MOTOR_R_PWM, MOTOR_R_DIR, MOTOR_R_SIGN);
DigitalOut motor_enable(MOTOR_ENABLE, 0);
CurrentLoop loop_l;
CurrentLoop loop_r;

Ticker ticker;
EventFlags flags;
constexpr uint32_t FLAG_SAMPLE = 1;
SampleRing<64> ring;  // 64 ms of slack for the serial link

Command command{Mode::Current, 0, 0};
// The speed loop: stepped by the ticker interrupt, commanded by the main thread inside a
// critical section.
cpe_drive_t drive;
// Interrupt-side state; the main thread reads the counters for its status line only.
uint32_t seq;
uint32_t dropped;
Mode last_mode = Mode::Current;
// The speed loop's events since the main thread last looked (CPE_DRIVE_EV_*), and the
// watchdog's last "no command for" time; the main thread reads and clears them in a critical
// section.
uint8_t drive_events;
uint32_t drive_timeout_after_us;

void on_tick()
{
    cpe_sample_t s;
    s.seq = seq++;
    s.t_us = us_ticker_read();
    s.enc_l = cpe_count_to_i32(enc_l.count());
    s.enc_r = cpe_count_to_i32(enc_r.count());
    float il = cur_l.read_ma();
    float ir = cur_r.read_ma();
    s.i_l_ma = round_to_i32(il);
    s.i_r_ma = round_to_i32(ir);

    // Stepped in every mode, so that its speed window is current when a command comes.
    cpe_drive_out_t d = cpe_drive_step(&drive, s.enc_l, s.enc_r, s.t_us);
    drive_events = static_cast<uint8_t>(drive_events | d.events);
    if ((d.events & CPE_DRIVE_EV_TIMEOUT) != 0u) {
        drive_timeout_after_us = d.timeout_after_us;
    }

    Command c = command;
    if (c.mode != last_mode) {
        loop_l.reset();
        loop_r.reset();
        last_mode = c.mode;
    }
    if (c.mode == Mode::Speed) {
        c.l = d.iref_l_ma;
        c.r = d.iref_r_ma;
    }
    if (c.mode != Mode::Duty) {
        s.iref_l_ma = c.l;
        s.iref_r_ma = c.r;
        motor_l.set(loop_l.step(static_cast<float>(c.l), il));
        motor_r.set(loop_r.step(static_cast<float>(c.r), ir));
    } else {
        // Open loop (for checking signs): there is no current reference to report.
        s.iref_l_ma = 0;
        s.iref_r_ma = 0;
        motor_l.set(static_cast<float>(c.l) * 1.0e-3f);
        motor_r.set(static_cast<float>(c.r) * 1.0e-3f);
    }

    if (!ring.push(s)) {
        dropped++;
    }
    flags.set(FLAG_SAMPLE);
}

// ---- main thread -------------------------------------------------------------------------

// One firmware text line: "cpe-fw: " + the formatted message + "\r\n".
void text(const char *fmt, ...)
{
    char buf[192] = "cpe-fw: ";
    constexpr size_t prefix = 8;
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(buf + prefix, sizeof buf - prefix - 2, fmt, ap);
    va_end(ap);
    size_t len = prefix + (n < 0 ? 0 : std::min(static_cast<size_t>(n), sizeof buf - prefix - 3));
    buf[len++] = '\r';
    buf[len++] = '\n';
    serial.write(buf, len);
}

// A bring-up command (I, D, S) takes the motors over from the speed loop at once.
void set_command(Mode mode, int32_t l, int32_t r)
{
    CriticalSectionLock lock;
    if (mode != Mode::Speed) {
        cpe_drive_release(&drive);
    }
    command = Command{mode, l, r};
}

const char *mode_name(Mode m, uint8_t drive_mode)
{
    switch (m) {
    case Mode::Current:
        return "current_ma";
    case Mode::Duty:
        return "duty_permille";
    case Mode::Speed:
        break;
    }
    switch (drive_mode) {
    case CPE_DRIVE_RUNNING:
        return "speed";
    case CPE_DRIVE_STOPPING:
        return "speed_stopping";
    default:
        return "speed_idle";
    }
}

// Counters of the host's lines, for the status line (main thread only).
uint32_t cmds_taken;
uint32_t cmds_refused;

int32_t clamp_i32(long v, int32_t limit)
{
    return static_cast<int32_t>(v > limit ? limit : (v < -limit ? -limit : v));
}

void print_status()
{
    Command c;
    uint32_t s, d;
    uint8_t dm;
    {
        CriticalSectionLock lock;
        c = command;
        s = seq;
        d = dropped;
        dm = drive.mode;
    }
    text("status seq=%" PRIu32 " dropped=%" PRIu32 " enc_err_l=%" PRIu32 " enc_err_r=%" PRIu32
         " mode=%s cmd=%" PRId32 ",%" PRId32 " cmds_taken=%" PRIu32 " cmds_refused=%" PRIu32,
         s, d, enc_l.errors(), enc_r.errors(), mode_name(c.mode, dm), c.l, c.r, cmds_taken,
         cmds_refused);
}

// The speed loop's events, as text (the formats of firmware/README.md, as the QEMU build's).
void report_drive_events()
{
    uint8_t ev;
    uint32_t after_us;
    {
        CriticalSectionLock lock;
        ev = drive_events;
        after_us = drive_timeout_after_us;
        drive_events = 0;
    }
    if ((ev & CPE_DRIVE_EV_TIMEOUT) != 0u) {
        text("watchdog: no valid command for %" PRIu32 " us: ramping down at %" PRId32 " mrad/s^2",
             after_us, DRIVE_PARAMS.max_decel_mrad_s2);
    }
    if ((ev & CPE_DRIVE_EV_STOPPED) != 0u) {
        text("stopped: zero current");
    }
}

class CommandReader {
public:
    CommandReader() { cpe_cmd_reader_init(&reader_); }

    // Consume whatever the host sent; act on each complete line.
    void poll()
    {
        char chunk[32];
        while (serial.readable()) {
            ssize_t n = serial.read(chunk, sizeof chunk);
            if (n <= 0) {
                return;
            }
            for (ssize_t k = 0; k < n; k++) {
                cpe_cmd_t cmd;
                cpe_cmd_status_t st = cpe_cmd_reader_feed(&reader_, static_cast<uint8_t>(chunk[k]),
                                                          DRIVE_PARAMS.max_speed_mrad_s, &cmd);
                if (st != CPE_CMD_NONE) {
                    line(st, cmd);
                }
            }
        }
    }

    // Non-zero I/D commands fall back to zero current if the host stops refreshing them (the
    // speed loop has its own watchdog, in cpe_drive_step).
    void check_timeout()
    {
        if (engaged_ && Kernel::Clock::now() - last_ > COMMAND_TIMEOUT) {
            set_command(Mode::Current, 0, 0);
            engaged_ = false;
            text("no command for %d ms: references set to zero",
                 static_cast<int>(std::chrono::milliseconds(COMMAND_TIMEOUT).count()));
        }
    }

    // Once a second: how many refusals were not shown one by one.
    void report_suppressed()
    {
        if (suppressed_ > 0) {
            text("cmd refused %" PRIu32 " more lines in the last second (not shown)", suppressed_);
        }
        suppressed_ = 0;
        shown_ = 0;
    }

private:
    // One complete line's verdict from the decoder.
    void line(cpe_cmd_status_t st, const cpe_cmd_t &cmd)
    {
        switch (st) {
        case CPE_CMD_BLANK:
            return;
        case CPE_CMD_NOT_A_SENTENCE:
            bring_up();
            return;
        case CPE_CMD_WHEELS: {
            {
                CriticalSectionLock lock;
                st = cpe_drive_wheels(&drive, &cmd, us_ticker_read());
                if (st == CPE_CMD_WHEELS) {
                    command = Command{Mode::Speed, 0, 0};
                }
            }
            if (st == CPE_CMD_WHEELS) {
                cmds_taken++;
                engaged_ = false;  // the I/D timeout no longer applies
                if (!speed_engaged_) {
                    speed_engaged_ = true;
                    text("speed commands from the host (limit %" PRId32 " mrad/s, timeout %" PRIu32
                         " us)", DRIVE_PARAMS.max_speed_mrad_s, DRIVE_PARAMS.timeout_us);
                }
                return;
            }
            break;
        }
        case CPE_CMD_STOP:
            stop_speed();
            cmds_taken++;
            speed_engaged_ = false;
            report(st, cmd);
            return;
        default:
            break;
        }
        cmds_refused++;
        if (shown_ < REFUSAL_REPORTS_PER_S) {
            shown_++;
            report(st, cmd);
        } else {
            suppressed_++;
        }
    }

    // $STOP: the speed loop ramps down at its deceleration limit, then frees the wheels.
    static void stop_speed()
    {
        CriticalSectionLock lock;
        cpe_drive_stop(&drive);
    }

    void report(cpe_cmd_status_t st, const cpe_cmd_t &cmd)
    {
        char buf[CPE_CMD_REPORT_MAX + 1];
        size_t n = cpe_cmd_report(buf, CPE_CMD_REPORT_MAX, st, &cmd, reader_.line, reader_.len);
        buf[n] = '\0';
        text("%s", buf);
    }

    // "I <l_ma> <r_ma>" | "D <l_permille> <r_permille>" | "S" | "?" (reader_.line, printable
    // ASCII, not starting with '$').
    void bring_up()
    {
        size_t len = reader_.len;
        if (len > 0 && reader_.line[len - 1] == '\r') {
            len--;
        }
        std::memcpy(line_, reader_.line, len);
        line_[len] = '\0';
        char *p = line_ + 1;
        char *end = nullptr;
        long l = strtol(p, &end, 10);
        bool has_l = end != p;
        p = end;
        long r = strtol(p, &end, 10);
        bool two = has_l && end != p && *end == '\0';

        switch (line_[0]) {
        case 'I':
            if (two) {
                set_command(Mode::Current, clamp_i32(l, IREF_LIMIT_MA), clamp_i32(r, IREF_LIMIT_MA));
                engage("current");
                return;
            }
            break;
        case 'D':
            if (two) {
                const auto limit = static_cast<int32_t>(DUTY_MAX * 1000.0f);
                set_command(Mode::Duty, clamp_i32(l, limit), clamp_i32(r, limit));
                engage("open-loop duty");
                return;
            }
            break;
        case 'S':
            set_command(Mode::Current, 0, 0);
            engaged_ = false;
            speed_engaged_ = false;
            text("stop: references set to zero");
            return;
        case '?':
            print_status();
            return;
        default:
            break;
        }
        cmds_refused++;
        text("unknown command \"%s\" (I <l_ma> <r_ma> | D <l_permille> <r_permille> | S | ? | $CMD1 | $STOP)",
             line_);
    }

    // Acknowledge only the first command of a run, not every refresh of a host's control loop.
    void engage(const char *what)
    {
        last_ = Kernel::Clock::now();
        speed_engaged_ = false;
        if (!engaged_) {
            engaged_ = true;
            text("%s commands from the host (timeout %d ms)", what,
                 static_cast<int>(std::chrono::milliseconds(COMMAND_TIMEOUT).count()));
        }
    }

    cpe_cmd_reader_t reader_{};
    char line_[CPE_CMD_MAX_LINE + 2] = {};
    bool engaged_ = false;
    bool speed_engaged_ = false;
    int shown_ = 0;          // refusals shown one by one this second
    uint32_t suppressed_ = 0; // and not shown
    Kernel::Clock::time_point last_{};
};

}  // namespace

// Route stdio (and Mbed's crash reports) through the same port, instead of a second driver
// on the same UART.
namespace mbed {
FileHandle *mbed_override_console(int)
{
    return &serial;
}
}  // namespace mbed

int main()
{
    text("boot: cpe firmware, wire format CPE1 v1, %d Hz, %d baud, built " __DATE__ " " __TIME__,
         static_cast<int>(1000000 / SAMPLE_PERIOD.count()), SERIAL_BAUD);
    text("commands: $CMD1,<seq>,<wl_mrad_s>,<wr_mrad_s>*CS | $STOP*CS | I <l_ma> <r_ma> | "
         "D <l_permille> <r_permille> | S | ?");
    if (int bad = cpe_drive_init(&drive, &DRIVE_PARAMS, us_ticker_read(), 0, 0)) {
        // A wrong constant in pins.h: never enable the motors.
        for (;;) {
            text("ERROR: speed loop parameter %d (of cpe_drive_params_t) out of range: fix pins.h", bad);
            ThisThread::sleep_for(1s);
        }
    }

    motor_l.period_us(PWM_PERIOD_US);  // one period for all PWM channels
    motor_l.set(0.0f);
    motor_r.set(0.0f);
    cur_l.init();
    cur_r.init();
    ThisThread::sleep_for(100ms);  // let the sensors and their filters settle, driver disabled
    cur_l.calibrate();
    cur_r.calibrate();
    text("current zero: l=%" PRId32 " r=%" PRId32 " (raw16; mid-scale 32768), %d uA per count",
         cur_l.zero(), cur_r.zero(), static_cast<int>(MA_PER_COUNT * 1000.0f));
    for (const CurrentSensor *c : {&cur_l, &cur_r}) {
        if (std::abs(c->zero() - 32768) > CURRENT_ZERO_TOLERANCE) {
            text("WARNING: %s current sensor zero is far from mid-scale: check its supply and wiring",
                 c == &cur_l ? "left" : "right");
        }
    }

    enc_l.start();
    enc_r.start();
    // Encoder edges must preempt the 1 kHz sampling interrupt, which takes ~40 us (ADC).
    NVIC_SetPriority(EINT3_IRQn, 0);
    NVIC_SetPriority(TIMER3_IRQn, 1);

    motor_enable = 1;
    ticker.attach(&on_tick, SAMPLE_PERIOD);
    text("running");

    static char out[8 * CPE_WIRE_MAX_LINE];
    CommandReader commands;
    auto next_status = Kernel::Clock::now() + STATUS_PERIOD;
    for (;;) {
        flags.wait_any_for(FLAG_SAMPLE, 20ms);
        size_t n = 0;
        cpe_sample_t s;
        while (ring.pop(s)) {
            n += cpe_wire_encode(&s, out + n, sizeof out - n);
            if (sizeof out - n < CPE_WIRE_MAX_LINE) {
                serial.write(out, n);
                n = 0;
            }
        }
        if (n > 0) {
            serial.write(out, n);
        }

        commands.poll();
        commands.check_timeout();
        report_drive_events();
        if (Kernel::Clock::now() >= next_status) {
            next_status += STATUS_PERIOD;
            commands.report_suppressed();
            print_status();
        }
    }
}
