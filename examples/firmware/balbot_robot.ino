// balbot_robot.ino - the loop of main.c for an Arduino-style board (e.g. a Teensy 4 or an
// ESP32 with a single-precision FPU; an Uno runs it too, see the README's MCU table).
// Copy balbot_controller.h/.c next to this sketch; regenerate them with
//     balbot export c --config examples/firmware.toml --out examples/firmware --float float
// The header is C++-safe (extern "C"). Odometry as in main.c: integer encoder differences,
// the heading kept in [-pi, pi); r, b and the counts per revolution are the config's. Each
// sample is printed over Serial as one CSV row of balbot-telemetry/1 (t, tilt, tilt_rate,
// phi_right, phi_left, tau_right, tau_left), the log `balbot identify` reads (see main.c).
#include <stdint.h>

#include "balbot_controller.h"

#ifndef BALBOT_ENCODER_CPR
#error "balbot_robot.ino: the config has no [sensors] encoder_cpr; set it and export again"
#endif

// board-specific: your encoders, IMU and motor drivers
int32_t readEncoder(int wheel);                // counts, 1 = right, 2 = left; relative to the body
void readImu(float *alpha, float *alpha_dot);  // rad, rad/s (NAN on a failed read)
void setTorques(float tau1, float tau2);       // N m

// the start pose of the scenario whose reference is run below (the line's)
static const float START_X = 1.0f, START_Y = 0.0f, START_THETA = 0.0f;
static const float PI_F = 3.14159265f, TWO_PI_F = 6.28318531f;
static const float COUNT_ANGLE = TWO_PI_F / (float)BALBOT_ENCODER_CPR;  // rad per count

struct Odometry {
  float x, y, theta;  // pose estimate: m, m, rad in [-pi, pi)
  int32_t c1, c2;     // the previous sample's counts
  float alpha;        // the previous sample's tilt
  bool started;
};

static balbot_state controller;
static Odometry odo = {START_X, START_Y, START_THETA, 0, 0, 0.0f, false};
static uint32_t next_us = 0;
static uint32_t k = 0;

static float wrap(float a) {
  if (a >= PI_F) {
    a -= TWO_PI_F;
  } else if (a < -PI_F) {
    a += TWO_PI_F;
  }
  return a;
}

// every field of m from the encoders and the IMU (nothing left from the stack)
static void odometryUpdate(balbot_measurement *m, int32_t c1, int32_t c2, float alpha, float alpha_dot) {
  float v = 0.0f, theta_dot = 0.0f;
  if (odo.started) {
    const int32_t d1 = (int32_t)((uint32_t)c1 - (uint32_t)odo.c1);
    const int32_t d2 = (int32_t)((uint32_t)c2 - (uint32_t)odo.c2);
    const float dtheta = (BALBOT_WHEEL_RADIUS / BALBOT_AXLE_LENGTH) * ((float)(d1 - d2) * COUNT_ANGLE);
    const float dphi = 0.5f * ((float)(d1 + d2) * COUNT_ANGLE);
    const float ds = BALBOT_WHEEL_RADIUS * (dphi + (alpha - odo.alpha));
    const float mid = odo.theta + 0.5f * dtheta;
    const float cm = cosf(mid), sm = sinf(mid);
    odo.x += ds * cm;
    odo.y += ds * sm;
    odo.theta = wrap(odo.theta + dtheta);
    v = ds / BALBOT_SAMPLE_TIME;
    theta_dot = dtheta / BALBOT_SAMPLE_TIME;
  }
  odo.started = true;
  odo.c1 = c1;
  odo.c2 = c2;
  odo.alpha = alpha;
  m->x = odo.x;
  m->y = odo.y;
  m->theta = odo.theta;
  m->alpha = alpha;
  m->alpha_dot = alpha_dot;
  m->v = v;
  m->theta_dot = theta_dot;
}

// the reference time of step k, s (see main.c)
static float referenceTime(uint32_t step) {
#ifdef BALBOT_STEPS_PER_SECOND
  return (float)(step / BALBOT_STEPS_PER_SECOND) + (float)(step % BALBOT_STEPS_PER_SECOND) * BALBOT_SAMPLE_TIME;
#else
  return (float)step * BALBOT_SAMPLE_TIME;
#endif
}

// v with `decimals` digits after the point ("nan" when not finite)
static char *putFixed(char *p, float v, int decimals) {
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
  uint32_t scale = 1;
  for (int i = 0; i < decimals; i++) {
    scale *= 10u;
  }
  if (v > 4.0e9f) {
    v = 4.0e9f;
  }
  uint32_t whole = (uint32_t)v;
  uint32_t frac = (uint32_t)((v - (float)whole) * (float)scale + 0.5f);
  if (frac >= scale) {
    whole++;
    frac -= scale;
  }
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
  for (int i = decimals - 1; i >= 0; i--) {
    digits[i] = (char)('0' + frac % 10u);
    frac /= 10u;
  }
  for (int i = 0; i < decimals; i++) {
    *p++ = digits[i];
  }
  return p;
}

static int32_t c1Start = 0, c2Start = 0;  // the logged wheel angles are relative to the start

static void telemetryRow(uint32_t step, int32_t c1, int32_t c2, const balbot_output *out) {
  char line[128];
  char *p = putFixed(line, referenceTime(step), 6);
  *p++ = ',';
  p = putFixed(p, controller.held[3], 6);  // tilt as the controller used it
  *p++ = ',';
  p = putFixed(p, controller.held[4], 6);  // tilt rate
  *p++ = ',';
  p = putFixed(p, (float)(int32_t)((uint32_t)c1 - (uint32_t)c1Start) * COUNT_ANGLE, 6);
  *p++ = ',';
  p = putFixed(p, (float)(int32_t)((uint32_t)c2 - (uint32_t)c2Start) * COUNT_ANGLE, 6);
  *p++ = ',';
  p = putFixed(p, out->tau1, 6);
  *p++ = ',';
  p = putFixed(p, out->tau2, 6);
  *p = 0;
  Serial.println(line);
}

void setup() {
  Serial.begin(115200);
  balbot_init(&controller);
  Serial.println("# balbot-telemetry/1 (examples/firmware/balbot_robot.ino)");
  Serial.println("t,tilt,tilt_rate,phi_right,phi_left,tau_right,tau_left");
  next_us = (uint32_t)micros();
}

void loop() {
  const uint32_t period_us = (uint32_t)(BALBOT_SAMPLE_TIME * 1e6f + 0.5f);
  while ((int32_t)((uint32_t)micros() - next_us) < 0) {
  }
  next_us += period_us;

  balbot_measurement m = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
  balbot_reference r;
  balbot_output out;
  float alpha = 0.0f, alpha_dot = 0.0f;
  readImu(&alpha, &alpha_dot);
  const int32_t c1 = readEncoder(1), c2 = readEncoder(2);
  if (k == 0) {
    c1Start = c1;
    c2Start = c2;
  }
  odometryUpdate(&m, c1, c2, alpha, alpha_dot);
  balbot_ref_line(referenceTime(k), &r);
  balbot_step(&controller, &m, &r, &out);
  setTorques(out.tau1, out.tau2);
  telemetryRow(k, c1, c2, &out);
  if (k < UINT32_MAX) {
    k++;
  }
}
