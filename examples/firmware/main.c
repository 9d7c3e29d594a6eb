/* main.c - where a bare-metal main loop calls the exported balbot controller.
 *
 * balbot_controller.h/.c in this folder are generated from ../firmware.toml:
 *     balbot export c --config examples/firmware.toml --out examples/firmware --float float
 * and CI keeps them in step with the reviewed config (the same command with --check).
 *
 * The board support below (hal_*) is yours: a timer tick every BALBOT_SAMPLE_TIME, the
 * two wheel encoders, the IMU's tilt estimate and rate, the motor drivers. Odometry is
 * done here exactly as balbot's firmware simulation assumes (balbot_cli/simulation/sensors.py):
 * heading from the encoder difference, path increment r (d phi_avg + d alpha), x, y by the
 * midpoint rule, v and theta' from differences over one sample.
 */
#include <math.h>
#include <stdint.h>

#include "balbot_controller.h"

#define WHEEL_RADIUS 0.10f      /* m, r of the config */
#define AXLE_LENGTH 0.40f       /* m, b of the config */
#define ENCODER_CPR 2048        /* counts per wheel revolution */
#define TWO_PI 6.28318531f

/* board support, provided by the firmware */
extern void hal_wait_for_tick(void);                 /* returns every BALBOT_SAMPLE_TIME s */
extern int32_t hal_encoder_counts(int wheel);        /* 1 = right, 2 = left; relative to the body */
extern void hal_imu(float *alpha, float *alpha_dot); /* tilt estimate (rad) and gyro rate (rad/s) */
extern void hal_set_torques(float tau1, float tau2); /* N m, to the motor drivers */
extern int hal_running(void);

typedef struct {
    float x, y, theta;          /* pose, m, m, rad */
    float phi_avg, alpha;       /* last encoder average and tilt, rad */
    int started;
} odometry;

static void odometry_update(odometry *o, balbot_measurement *m, int32_t c1, int32_t c2, float alpha,
                            float alpha_dot)
{
    const float q1 = (float)c1 * (TWO_PI / (float)ENCODER_CPR);
    const float q2 = (float)c2 * (TWO_PI / (float)ENCODER_CPR);
    const float theta = (WHEEL_RADIUS / AXLE_LENGTH) * (q1 - q2);  /* + the initial heading */
    const float phi_avg = 0.5f * (q1 + q2);
    float v = 0.0f, theta_dot = 0.0f;
    if (o->started) {
        const float ds = WHEEL_RADIUS * ((phi_avg - o->phi_avg) + (alpha - o->alpha));
        const float mid = 0.5f * (theta + o->theta);
        o->x += ds * cosf(mid);
        o->y += ds * sinf(mid);
        v = ds / BALBOT_SAMPLE_TIME;
        theta_dot = (theta - o->theta) / BALBOT_SAMPLE_TIME;
    }
    o->started = 1;
    o->theta = theta;
    o->phi_avg = phi_avg;
    o->alpha = alpha;
    m->x = o->x;
    m->y = o->y;
    m->theta = theta;
    m->alpha = alpha;
    m->alpha_dot = alpha_dot;
    m->v = v;
    m->theta_dot = theta_dot;
}

int main(void)
{
    balbot_state controller;
    odometry odo = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0};
    uint32_t k = 0;

    odo.x = 0.0f;   /* the start pose of the scenario, here the line's */
    odo.y = 0.0f;
    balbot_init(&controller);
    while (hal_running()) {
        balbot_measurement m;
        balbot_reference r;
        balbot_output out;
        float alpha, alpha_dot;

        hal_wait_for_tick();
        hal_imu(&alpha, &alpha_dot);
        odometry_update(&odo, &m, hal_encoder_counts(1), hal_encoder_counts(2), alpha, alpha_dot);
        balbot_ref_line((float)k * BALBOT_SAMPLE_TIME, &r);
        balbot_step(&controller, &m, &r, &out);
        hal_set_torques(out.tau1, out.tau2);  /* out.saturated: the law asked for more */
        k++;
    }
    hal_set_torques(0.0f, 0.0f);
    return 0;
}
