// Pin assignments, sign conventions, sensor scaling and loop gains of the cpe firmware for the
// mbed LPC1768: everything a lab changes for its own robot is in this one header.
//
// Conventions the host relies on (see firmware/README.md):
//   * Left wheel = the wheel at y = +W/2: on your left standing behind the robot, looking the
//     way it drives forward.
//   * enc_l / enc_r increase when the wheel rolls forward.
//   * i_*_ma and iref_*_ma are positive for current that drives the wheel forward.
// The *_SIGN constants below make the hardware meet them without rewiring.
#ifndef CPE_PINS_H
#define CPE_PINS_H

#include "mbed.h"

#include <cstdint>

namespace cpe {

// ---------------------------------------------------------------------------------------------
// Serial link to the host: the mbed's USB serial port (interface chip, UART0 = P0.2/P0.3).
// If the interface chip's USB bridge cannot sustain the baud rate (the host reports seq gaps or
// bad checksums), wire a USB-UART adapter to p9 (TX) / p10 (RX), UART3, and use those here.
constexpr PinName SERIAL_TX = USBTX;
constexpr PinName SERIAL_RX = USBRX;
constexpr int SERIAL_BAUD = MBED_CONF_APP_SERIAL_BAUD;  // mbed_app.json: 921600

// ---------------------------------------------------------------------------------------------
// Quadrature encoders, x4 decoded in GPIO interrupts (InterruptIn on both edges of A and B).
//
// Why not the LPC1768's QEI peripheral: its inputs MCI0/MCI1 are P1.20/P1.23, which the mbed
// board wires to LED2/LED4 and does not bring out to any DIP pin; and there is only one QEI
// for two wheels anyway. GPIO interrupts exist only on ports 0 and 2, so all four lines are on
// port 0 pins.
//
// Budget: every edge costs one EINT3 interrupt (a few microseconds with mbed's dispatch).
// Keep the total edge rate of both wheels under about 50 000 edges/s: e.g. a 1000 count/rev
// (x4) encoder on the wheel shaft is fine up to 25 rev/s per wheel. An encoder on the motor
// shaft before a high-ratio gearbox can exceed that; then move it to the wheel or use a
// board with hardware counters. Missed edges are counted and reported (enc_err_*).
constexpr PinName ENC_L_A = p5;  // P0.9
constexpr PinName ENC_L_B = p6;  // P0.8
constexpr PinName ENC_R_A = p7;  // P0.7
constexpr PinName ENC_R_B = p8;  // P0.6
// For open-collector encoder outputs keep the pull-up; for push-pull outputs it is harmless
// (the LPC1768's digital pins are 5 V tolerant, so a 5 V push-pull encoder may drive them;
// then set PullNone).
constexpr PinMode ENC_PULL = PullUp;
// The decoder counts up when A leads B. +1 if that is forward for this wheel, -1 if not.
// Mirror-image mounting usually makes the two wheels opposite.
constexpr int ENC_L_SIGN = +1;
constexpr int ENC_R_SIGN = -1;

// ---------------------------------------------------------------------------------------------
// Current sensors: one bidirectional Hall sensor in series with each motor, powered from the
// mbed's 3.3 V (VOUT), output to an analog input. Reference part: Allegro ACS711 (+-15.5 A
// range, 90 mV/A, zero current at VCC/2 = 1.65 V). Put an RC low-pass between the sensor and
// the pin (1 kOhm + 100 nF, 1.6 kHz): the ADC samples once per millisecond, and unfiltered
// 20 kHz PWM ripple would alias into the measurement.
//
// Scaling: AnalogIn gives a 16-bit reading of 0..3.3 V (12-bit ADC, median of 3 conversions).
//   i_mA = (raw - zero) * ADC_FULL_SCALE_MV / 65536 / SENSE_MV_PER_A * 1000
// One 12-bit step is 3300 / 4096 / 0.090 = 8.95 mA, in line with the estimator's default
// current_noise_ma = 10. `zero` is measured at boot with the motor driver disabled.
constexpr PinName CURRENT_L = p15;  // P0.23, AD0.0
constexpr PinName CURRENT_R = p16;  // P0.24, AD0.1
constexpr float ADC_FULL_SCALE_MV = 3300.0f;
constexpr float SENSE_MV_PER_A = 90.0f;
constexpr float MA_PER_COUNT = ADC_FULL_SCALE_MV / 65536.0f / SENSE_MV_PER_A * 1000.0f;
// +1 if the sensor's output rises when the motor drives its wheel forward, -1 if it falls.
constexpr int CURRENT_L_SIGN = +1;
constexpr int CURRENT_R_SIGN = +1;
// A zero reading further than this from mid-scale (raw16) at boot is reported as suspect.
constexpr int32_t CURRENT_ZERO_TOLERANCE = 4000;

// ---------------------------------------------------------------------------------------------
// Motor driver: one PWM + one direction input per motor (a "PWM/DIR" or "PHASE/ENABLE" H-bridge,
// e.g. Cytron MDD10A, Pololu DRV8835 in PHASE/ENABLE mode), and an active-high enable (or
// nSLEEP) line that is held low until the current sensors are calibrated.
constexpr PinName MOTOR_L_PWM = p21;  // P2.5, PWM1.6
constexpr PinName MOTOR_R_PWM = p22;  // P2.4, PWM1.5
constexpr PinName MOTOR_L_DIR = p23;  // P2.3 (used as GPIO)
constexpr PinName MOTOR_R_DIR = p24;  // P2.2 (used as GPIO)
constexpr PinName MOTOR_ENABLE = p25; // P2.1 (used as GPIO)
// All PwmOut channels of the LPC1768 share one period (PWM1 MR0). 50 us = 20 kHz, above
// hearing; it gives 1200 duty steps (PWM clock 24 MHz).
constexpr int PWM_PERIOD_US = 50;
// +1 if a positive command (DIR high) drives this wheel forward, -1 if it drives it backward.
constexpr int MOTOR_L_SIGN = +1;
constexpr int MOTOR_R_SIGN = -1;
// Never command more than this duty (some bootstrap drivers need a little off-time).
constexpr float DUTY_MAX = 0.95f;

// ---------------------------------------------------------------------------------------------
// Current loop: PI per motor at the 1 kHz sample rate, output = duty in [-DUTY_MAX, DUTY_MAX].
// At 1 ms the winding's L/R (typically 0.2..1 ms) is not resolved and the motor looks like a
// gain V_bus / R from duty to current, so the loop is essentially the integrator:
//   crossover ~ KI * V_bus / R.
// Starting values for a 12 V supply and a 2 Ohm winding: crossover 2 pi * 50 Hz, KP at 30 % of
// the gain that would overshoot in one sample. For other motors scale both by R / V_bus.
constexpr float CURRENT_KP = 5.0e-5f;  // duty per mA
constexpr float CURRENT_KI = 5.0e-2f;  // duty per (mA * s)
constexpr int32_t IREF_LIMIT_MA = 3000;

// ---------------------------------------------------------------------------------------------
// Wheel-speed loop ($CMD1 / $STOP from the host; cpe_drive.c), on top of the current loop: a PI
// per wheel on wheel speed, with feed-forward, giving the current reference. Integers, as the
// C core wants them (uA gains). The values are the reference robot's (protocol/configs/r1.toml:
// 5 cm wheels, 8 kg, 0.6 N m/A at the wheel) and cpe_sim::speed_loop's defaults; for another
// robot scale the gains by (its wheel's inertia share, its friction) / its torque constant.
constexpr uint32_t ENC_COUNTS_PER_REV = 4096;         // x4 counts per wheel revolution
constexpr int32_t SPEED_LIMIT_MRAD_S = 20000;         // $CMD1 beyond this is refused (1 m/s)
constexpr int32_t SPEED_ACCEL_MRAD_S2 = 20000;        // ramp while a wheel speeds up (1 m/s^2)
constexpr int32_t SPEED_DECEL_MRAD_S2 = 40000;        // ramp while it slows down, stops (2 m/s^2)
constexpr int32_t SPEED_CURRENT_LIMIT_MA = 3000;      // the speed loop's current reference limit
constexpr uint32_t SPEED_TIMEOUT_US = 500000;         // no valid $CMD1 for this long: stop
constexpr int32_t SPEED_KP_UA_PER_RAD_S = 666667;     // 0.4 N m s/rad / 0.6 N m/A
constexpr int32_t SPEED_KI_UA_PER_RAD = 10000000;     // 6 N m/rad / 0.6 N m/A
constexpr int32_t SPEED_KV_UA_PER_RAD_S = 3333;       // viscous friction 0.002 N m s/rad
constexpr int32_t SPEED_KA_UA_PER_RAD_S2 = 23333;     // inertia 0.014 kg m^2 per wheel
constexpr int32_t SPEED_COULOMB_UA = 83333;           // Coulomb friction 0.05 N m
constexpr uint8_t SPEED_WINDOW_SAMPLES = 10;          // measured speed over 10 ms
// Refused command lines reported one by one, at most this many a second (the rest are counted
// in a summary line once a second: the text shares the link with the 1 kHz samples).
constexpr int REFUSAL_REPORTS_PER_S = 10;

// ---------------------------------------------------------------------------------------------
// Timing and host commands.
constexpr auto SAMPLE_PERIOD = std::chrono::microseconds(1000);  // 1 kHz, the wire format's rate
constexpr float SAMPLE_DT_S = 1.0e-3f;
// Non-zero I/D references or duties from the host fall back to zero current if no command
// refreshes them for this long (the host died or the cable was pulled). The speed loop has its
// own, SPEED_TIMEOUT_US.
constexpr auto COMMAND_TIMEOUT = std::chrono::milliseconds(500);
// How often a status text line is printed.
constexpr auto STATUS_PERIOD = std::chrono::seconds(1);

}  // namespace cpe

#endif  // CPE_PINS_H
