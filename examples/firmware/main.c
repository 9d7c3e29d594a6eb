/* main.c - where a bare-metal main loop calls the exported balbot controller.
 *
 * balbot_controller.h/.c in this folder are generated from ../firmware.toml:
 *     balbot export c --config examples/firmware.toml --out examples/firmware --float float
 * and CI keeps them in step with the reviewed config (the same command with --check).
 *
 * The board support below (hal_*) is yours: a timer tick every BALBOT_SAMPLE_TIME, the
 * two wheel encoders, the IMU's tilt estimate and rate, the motor drivers. A failed read
 * may return NAN: the controller's fault policy bridges it (balbot_controller.h).
 *
 * Odometry is done here as balbot's firmware simulation assumes
 * (balbot_cli/simulation/sensors.py): heading from the encoder difference (r/b), path
 * increment r (d phi_avg + d alpha), x, y by the midpoint rule, v and theta' from the
 * differences over one sample. The encoders are differenced as integers (a float count
 * loses whole counts after 2^24 of them, about 3.3 km on 0.2 m wheels at 2048 counts) and
 * the heading is kept in [-pi, pi). The wheel radius, axle length and counts per
 * revolution are the config's (BALBOT_WHEEL_RADIUS, BALBOT_AXLE_LENGTH, BALBOT_ENCODER_CPR).
 *
 * Each sample is printed over the serial port as one CSV row of the balbot-telemetry/1
 * format (t, tilt, tilt_rate, phi_right, phi_left, tau_right, tau_left; rad, rad/s, N m):
 * the log `balbot identify` reads. The tilt and rate are those the controller used (after
 * its fault policy: a failed read shows as the last finite value), the wheel angles come
 * from the encoder counts (relative to the body, from the start), the torques are the
 * commands of this sample (they reach the wheels BALBOT_DELAY later). With an
 * [firmware.excitation] table in the config the controller adds the identification PRBS.
 */
#include <math.h>
#include <stdint.h>

#include "balbot_controller.h"

#ifndef BALBOT_ENCODER_CPR
#error "main.c: the config has no [sensors] encoder_cpr (counts per wheel revolution); set it and export again"
#endif

/* The start pose of the scenario the reference below belongs to (the line's: x = 1 m). */
#ifndef START_X
#define START_X 1.0f
#endif
#ifndef START_Y
#define START_Y 0.0f
#endif
#ifndef START_THETA
#define START_THETA 0.0f
#endif

#define PI_F 3.14159265f
#define TWO_PI_F 6.28318531f
#define COUNT_ANGLE (TWO_PI_F / (float)BALBOT_ENCODER_CPR) /* rad per encoder count */

/* board support, provided by the firmware */
extern void hal_wait_for_tick(void);                 /* returns every BALBOT_SAMPLE_TIME s */
extern int32_t hal_encoder_counts(int wheel);        /* 1 = right, 2 = left; relative to the body */
extern void hal_imu(float *alpha, float *alpha_dot); /* tilt estimate (rad) and gyro rate (rad/s) */
extern void hal_set_torques(float tau1, float tau2); /* N m, to the motor drivers */
extern int hal_running(void);
extern void hal_serial_write(const char *text);      /* to the serial port (a line, with its newline) */

typedef struct {
    float x, y, theta; /* pose estimate: m, m, rad in [-pi, pi) */
    int32_t c1, c2;    /* the previous sample's encoder counts */
    float alpha;       /* the previous sample's tilt, rad */
    int started;
} odometry;

/* An angle in [-pi, pi) from one within a turn of it. */
static float wrap(float a)
{
    if (a >= PI_F) {
        a -= TWO_PI_F;
    } else if (a < -PI_F) {
        a += TWO_PI_F;
    }
    return a;
}

/* Counts since the last sample; the unsigned difference is right across a counter wrap. */
static int32_t count_delta(int32_t now, int32_t before)
{
    return (int32_t)((uint32_t)now - (uint32_t)before);
}

static void odometry_update(odometry *o, balbot_measurement *m, int32_t c1, int32_t c2, float alpha,
                            float alpha_dot)
{
    float v = 0.0f, theta_dot = 0.0f; /* at the first sample: at rest */
    if (o->started) {
        const int32_t d1 = count_delta(c1, o->c1);
        const int32_t d2 = count_delta(c2, o->c2);
        const float dtheta = (BALBOT_WHEEL_RADIUS / BALBOT_AXLE_LENGTH) * ((float)(d1 - d2) * COUNT_ANGLE);
        const float dphi = 0.5f * ((float)(d1 + d2) * COUNT_ANGLE);
        const float ds = BALBOT_WHEEL_RADIUS * (dphi + (alpha - o->alpha));
        const float mid = o->theta + 0.5f * dtheta;
        const float cm = cosf(mid), sm = sinf(mid); /* (avr-libc's cosf is its 32-bit double cos) */
        o->x += ds * cm;
        o->y += ds * sm;
        o->theta = wrap(o->theta + dtheta);
        v = ds / BALBOT_SAMPLE_TIME;
        theta_dot = dtheta / BALBOT_SAMPLE_TIME;
    }
    o->started = 1;
    o->c1 = c1;
    o->c2 = c2;
    o->alpha = alpha;
    m->x = o->x;
    m->y = o->y;
    m->theta = o->theta;
    m->alpha = alpha;
    m->alpha_dot = alpha_dot;
    m->v = v;
    m->theta_dot = theta_dot;
}

/* The reference time of step k, s: whole seconds and the samples within one apart, so no
 * count is lost converting k (a float holds t itself only to 2^-24 of it: 62 ms after a
 * week; start a new reference, k = 0, for each run). */
static float reference_time(uint32_t k)
{
#ifdef BALBOT_STEPS_PER_SECOND
    return (float)(k / BALBOT_STEPS_PER_SECOND) + (float)(k % BALBOT_STEPS_PER_SECOND) * BALBOT_SAMPLE_TIME;
#else
    return (float)k * BALBOT_SAMPLE_TIME;
#endif
}

/* Writes v with `decimals` digits after the point; "nan" for a non-finite value. */
static char *put_fixed(char *p, float v, int decimals)
{
    uint32_t scale = 1u, whole, frac;
    char digits[12];
    int n = 0, i;
    if (!(v - v == 0.0f)) {
        *p++ = 'n';
        *p++ = 'a';
        *p++ = 'n';
        return p;
    }
    if (v < 0.0f) {
        *p++ = '-';
        v = -v;
    }
    for (i = 0; i < decimals; i++) {
        scale *= 10u;
    }
    if (v > 4.0e9f) {
        v = 4.0e9f;
    }
    whole = (uint32_t)v;
    frac = (uint32_t)((v - (float)whole) * (float)scale + 0.5f);
    if (frac >= scale) {
        whole++;
        frac -= scale;
    }
    do {
        digits[n++] = (char)('0' + whole % 10u);
        whole /= 10u;
    } while (whole);
    while (n) {
        *p++ = digits[--n];
    }
    *p++ = '.';
    for (i = decimals - 1; i >= 0; i--) {
        digits[i] = (char)('0' + frac % 10u);
        frac /= 10u;
    }
    for (i = 0; i < decimals; i++) {
        *p++ = digits[i];
    }
    return p;
}

/* The time of step k, "s.ssssss", exact: whole seconds, then the samples within one. */
static char *put_time(char *p, uint32_t k)
{
#if defined(BALBOT_STEPS_PER_SECOND) && (1000000u % BALBOT_STEPS_PER_SECOND == 0u)
    const uint32_t us = (k % BALBOT_STEPS_PER_SECOND) * (1000000u / BALBOT_STEPS_PER_SECOND);
    uint32_t whole = k / BALBOT_STEPS_PER_SECOND, div = 100000u;
    char digits[12];
    int n = 0;
    do {
        digits[n++] = (char)('0' + whole % 10u);
        whole /= 10u;
    } while (whole);
    while (n) {
        *p++ = digits[--n];
    }
    *p++ = '.';
    for (; div; div /= 10u) {
        *p++ = (char)('0' + (us / div) % 10u);
    }
    return p;
#else
    return put_fixed(p, reference_time(k), 6);
#endif
}

/* One balbot-telemetry/1 row. */
static void telemetry_row(uint32_t k, const balbot_state *s, int32_t c1, int32_t c2, const balbot_output *out)
{
    char line[128];
    char *p = put_time(line, k);
    *p++ = ',';
    p = put_fixed(p, s->held[3], 6); /* tilt as the controller used it */
    *p++ = ',';
    p = put_fixed(p, s->held[4], 6); /* tilt rate */
    *p++ = ',';
    p = put_fixed(p, (float)c1 * COUNT_ANGLE, 6);
    *p++ = ',';
    p = put_fixed(p, (float)c2 * COUNT_ANGLE, 6);
    *p++ = ',';
    p = put_fixed(p, out->tau1, 6);
    *p++ = ',';
    p = put_fixed(p, out->tau2, 6);
    *p++ = '\n';
    *p = 0;
    hal_serial_write(line);
}

int main(void)
{
    balbot_state controller;
    odometry odo = {START_X, START_Y, START_THETA, 0, 0, 0.0f, 0};
    uint32_t k = 0u;

    int32_t c1_0 = 0, c2_0 = 0; /* the counts at the start: the logged angles are relative to them */

    balbot_init(&controller);
    hal_serial_write("# balbot-telemetry/1 (examples/firmware/main.c)\n");
    hal_serial_write("t,tilt,tilt_rate,phi_right,phi_left,tau_right,tau_left\n");
    while (hal_running()) {
        balbot_measurement m = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
        balbot_reference r;
        balbot_output out;
        float alpha = 0.0f, alpha_dot = 0.0f;
        int32_t c1, c2;

        hal_wait_for_tick();
        hal_imu(&alpha, &alpha_dot);
        c1 = hal_encoder_counts(1);
        c2 = hal_encoder_counts(2);
        if (k == 0u) {
            c1_0 = c1;
            c2_0 = c2;
        }
        odometry_update(&odo, &m, c1, c2, alpha, alpha_dot);
        balbot_ref_line(reference_time(k), &r);
        balbot_step(&controller, &m, &r, &out);
        hal_set_torques(out.tau1, out.tau2); /* out.saturated: clipped; out.fault: see the header */
        telemetry_row(k, &controller, count_delta(c1, c1_0), count_delta(c2, c2_0), &out);
        if (k < UINT32_MAX) {
            k++;
        }
    }
    hal_set_torques(0.0f, 0.0f);
    return 0;
}
