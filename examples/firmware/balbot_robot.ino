// balbot_robot.ino - the same loop as main.c for an Arduino-style board (e.g. a Teensy 4
// or an ESP32 with a single-precision FPU). Copy balbot_controller.h/.c next to this sketch;
// regenerate them with
//     balbot export c --config examples/firmware.toml --out examples/firmware --float float
extern "C" {
#include "balbot_controller.h"
}

balbot_state controller;
unsigned long next_us;
unsigned long k = 0;

// board-specific: your encoders, IMU and motor drivers
long readEncoder(int wheel);                  // counts, 1 = right, 2 = left
void readImu(float *alpha, float *alpha_dot);  // rad, rad/s
void setTorques(float tau1, float tau2);       // N m

void setup() {
  balbot_init(&controller);
  next_us = micros();
}

void loop() {
  const unsigned long period_us = (unsigned long)(BALBOT_SAMPLE_TIME * 1e6f);
  while ((long)(micros() - next_us) < 0) {
  }
  next_us += period_us;

  balbot_measurement m;   // odometry as in main.c: odometry_update(...)
  balbot_reference r;
  balbot_output out;
  float alpha, alpha_dot;
  readImu(&alpha, &alpha_dot);
  // ... m.x, m.y, m.theta, m.v, m.theta_dot from readEncoder(1), readEncoder(2) and alpha ...
  m.alpha = alpha;
  m.alpha_dot = alpha_dot;
  balbot_ref_line(k * BALBOT_SAMPLE_TIME, &r);
  balbot_step(&controller, &m, &r, &out);
  setTorques(out.tau1, out.tau2);
  k++;
}
