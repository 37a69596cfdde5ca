/* Compile-time constants of the heli rig firmware (documented in firmware/README.md). */
#ifndef HELI_CONFIG_H
#define HELI_CONFIG_H

#define FW_VERSION "1.0.0"
#define PROTO_VERSION 1

#define UART_BAUD 115200UL

/* Timing: timer 3/4 count at F_CPU / 8 = 2 MHz, i.e. 0.5 us per count */
#define PWM_PRESCALER 8
#define PWM_TOP 39999U          /* 40000 counts = 20 ms = 50 Hz */
#define TICK_OCR 5000U          /* the tick fires 2.5 ms into each PWM period */
#define TICK_HZ 50
#define APPLY_MIN_TCNT 5000U    /* outputs are written only after the tick of the period ... */
#define APPLY_MAX_TCNT 39800U   /* ... and not in the last 100 us before the next period */

/* Pulse widths in timer counts (0.5 us) */
#define PULSE_MIN 2000U          /* 1000 us */
#define PULSE_MAX 4000U          /* 2000 us */
#define PULSE_NEUTRAL 3000U      /* 1500 us: servo centre */
#define PULSE_ESC_IDLE 2000U     /* 1000 us: ESC idle */

/* Board-side watchdog: no valid command line for this many ticks -> safe + latched */
#define CMD_TIMEOUT_TICKS 5
/* On a latch the PWM period restarts this many counts (0.5 us) before its end: safe pulses
 * start ~10 us after the decision */
#define LATCH_RESTART_COUNTS 20U
/* ESC guard: the ESC output rises at most this much per 20 ms tick (falls at once) */
#define ESC_SLEW_US_PER_TICK 10
#define ESC_SLEW_COUNTS (2 * ESC_SLEW_US_PER_TICK)

/* Status line every STATUS_EVERY_TICKS ticks (1 s) and after each state change */
#define STATUS_EVERY_TICKS 50

/* Line buffer: a command is 25 chars; anything longer than this is an overlong bad line */
#define LINE_MAX 40

/* TWI bit rate: 400 kHz = F_CPU / (16 + 2 * TWBR) */
#define TWI_TWBR 12
/* busy-wait bound for one TWI step / one ADC conversion (loop iterations) */
#define TWI_SPIN_MAX 4000U
#define ADC_SPIN_MAX 4000U

#endif
