/* replay.c - the exported controller over a recorded sequence, on a microcontroller.
 *
 * Built by tests/mcu_targets.py for an ATmega328P (avr-gcc, run in simavr) or a Cortex-M4F
 * (arm-none-eabi-gcc, run in QEMU's netduinoplus2, an STM32F405, with semihosting). Each
 * sample k of replay_data.h holds the measurement (7 words) and the reference (10) as the
 * bit patterns of the export's real type; the step's applied torques are printed as bit
 * patterns (exact), with the fault bits and the step's cost:
 *     <tau1 bits> <tau2 bits> <fault> <ticks>
 * AVR: ticks are CPU cycles (Timer1 at the clock, the timer read's overhead removed).
 * Cortex-M: SysTick at the core clock while QEMU runs with -icount shift=0 (one instruction
 * per ns), so ticks / (ticks per instruction, printed first by "calib") count instructions.
 */
#include <stdint.h>
#include <string.h>

#include "balbot_controller.h"
#include "replay_data.h"

#if defined(__AVR__)
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>

#define WORD(k, i) pgm_read_dword(&REPLAY[k][i])

static void out_char(char c)
{
    while (!(UCSR0A & (1 << UDRE0))) {
    }
    UDR0 = (uint8_t)c;
}

static void target_init(void)
{
    UBRR0 = 0;
    UCSR0B = (1 << TXEN0);
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    TCCR1A = 0;
    TCCR1B = (1 << CS10); /* Timer1 at the CPU clock */
}

static void clock_start(void)
{
    TIFR1 = (1 << TOV1);
    TCNT1 = 0;
}

static uint32_t clock_stop(void)
{
    uint32_t c = TCNT1;
    if (TIFR1 & (1 << TOV1)) {
        c += 65536UL;
    }
    return c;
}

static void target_exit(void)
{
    cli();
    sleep_cpu(); /* simavr ends the run: sleeping with interrupts off */
}

#else /* Cortex-M in QEMU, semihosting */

#define WORD(k, i) REPLAY[k][i]
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

static char line[96];
static unsigned line_len = 0;
static uint32_t t_start = 0;

static int semihost(int op, void *arg)
{
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static void out_char(char c)
{
    line[line_len++] = c;
    if (c == '\n' || line_len + 1 >= sizeof line) {
        line[line_len] = 0;
        semihost(0x04, line); /* SYS_WRITE0 */
        line_len = 0;
    }
}

static void target_init(void)
{
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enabled, the core clock, no interrupt */
}

static void clock_start(void)
{
    t_start = SYST_CVR;
}

static uint32_t clock_stop(void)
{
    return (t_start - SYST_CVR) & 0xFFFFFFu; /* a down-counter */
}

static void target_exit(void)
{
    uint32_t block[2] = {0x20026u, 0u}; /* ADP_Stopped_ApplicationExit, status 0 */
    semihost(0x20, block);              /* SYS_EXIT_EXTENDED */
    for (;;) {
    }
}
#endif

static void out_hex(uint32_t v, int digits)
{
    int i;
    for (i = digits - 1; i >= 0; i--) {
        out_char("0123456789abcdef"[(v >> (4 * i)) & 15u]);
    }
}

static void out_dec(uint32_t v)
{
    char b[11];
    int i = 10;
    b[i] = 0;
    do {
        b[--i] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    while (b[i]) {
        out_char(b[i++]);
    }
}

static balbot_real load(uint16_t k, uint8_t i)
{
    balbot_real v;
#if BALBOT_REAL_BITS == 64
    uint32_t w[2];
    w[0] = WORD(k, 2 * i);
    w[1] = WORD(k, 2 * i + 1);
#else
    uint32_t w[1];
    w[0] = WORD(k, i);
#endif
    memcpy(&v, w, sizeof v);
    return v;
}

static void out_real(balbot_real v)
{
    uint32_t w[BALBOT_REAL_BITS / 32];
    memcpy(w, &v, sizeof v);
#if BALBOT_REAL_BITS == 64
    out_hex(w[1], 8);
#endif
    out_hex(w[0], 8);
}

static void calibrate(void)
{
#if !defined(__AVR__)
    uint32_t t; /* 2 x 5000 instructions (subs, bne) */
    clock_start();
    __asm__ volatile("movw r2, #5000\n1: subs r2, #1\n bne 1b" ::: "r2", "cc");
    t = clock_stop();
    out_char('c');
    out_char(' ');
    out_dec(t);
    out_char('\n');
#endif
}

int main(void)
{
    balbot_state s;
    uint16_t k;
    uint32_t overhead;
    target_init();
    calibrate();
    clock_start();
    overhead = clock_stop(); /* the cost of reading the clock itself */
    balbot_init(&s);
    for (k = 0; k < REPLAY_N; k++) {
        balbot_measurement m;
        balbot_reference r;
        balbot_output out;
        uint32_t ticks;
        m.x = load(k, 0);
        m.y = load(k, 1);
        m.theta = load(k, 2);
        m.alpha = load(k, 3);
        m.alpha_dot = load(k, 4);
        m.v = load(k, 5);
        m.theta_dot = load(k, 6);
        r.x = load(k, 7);
        r.y = load(k, 8);
        r.vx = load(k, 9);
        r.vy = load(k, 10);
        r.v = load(k, 11);
        r.theta = load(k, 12);
        r.theta_dot = load(k, 13);
        r.theta_ddot = load(k, 14);
        r.v_dot = load(k, 15);
        r.v_ddot = load(k, 16);
        clock_start();
        balbot_step(&s, &m, &r, &out);
        ticks = clock_stop() - overhead;
        out_real(out.tau1);
        out_char(' ');
        out_real(out.tau2);
        out_char(' ');
        out_hex(out.fault, 3);
        out_char(' ');
        out_dec(ticks);
        out_char('\n');
    }
    target_exit();
    return 0;
}
