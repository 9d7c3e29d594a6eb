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

int main(void)
{
    balbot_state controller;
    odometry odo = {START_X, START_Y, START_THETA, 0, 0, 0.0f, 0};
    uint32_t k = 0u;

    balbot_init(&controller);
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
        odometry_update(&odo, &m, c1, c2, alpha, alpha_dot);
        balbot_ref_line(reference_time(k), &r);
        balbot_step(&controller, &m, &r, &out);
        hal_set_torques(out.tau1, out.tau2); /* out.saturated: clipped; out.fault: see the header */
        if (k < UINT32_MAX) {
            k++;
        }
    }
    hal_set_torques(0.0f, 0.0f);
    return 0;
}
