/* Heli rig firmware for the Arduino Mega 2560 (ATmega2560 @ 16 MHz).
 *
 * 50 Hz tick (timer 3 compare B): read the SEN-10724 over TWI (and A0..A2 after `#JOINTS n`),
 * send one sample line (thesis table 3.1, Arduino %u), run the board-side watchdog and the
 * ESC slew guard. Host lines (table 3.2 commands, `#ARM`, `#JOINTS n`) arrive through the
 * interrupt-driven UART ring and are handled in the main loop; a bad line is counted and
 * never acted on. Protocol and constants: /work/FW_CONTRACT.md, firmware/README.md.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdlib.h>
#include <string.h>
#include <util/atomic.h>

#include "config.h"
#include "pins.h"
#include "sensors.h"
#include "twi.h"
#include "uart.h"

#ifdef HELI_DEBUG_HANG
#define FW_BUILD FW_VERSION "+debug"
#else
#define FW_BUILD FW_VERSION
#endif

/* ---- reset cause: saved before the C runtime starts, WDT off until main enables it ---- */
uint8_t mcusr_at_boot __attribute__((section(".noinit")));
void early_init(void) __attribute__((naked, used, section(".init3")));
void early_init(void) {
    mcusr_at_boot = MCUSR;
    MCUSR = 0;  /* WDRF must be cleared before WDE can be */
    wdt_disable();
}

enum { ST_LATCHED, ST_ARMED };
enum { CAUSE_BOOT, CAUSE_TIMEOUT, CAUSE_WDT, CAUSE_NONE };
static const char *const cause_name[] = {"boot", "timeout", "wdt", "none"};

static uint8_t state = ST_LATCHED, cause = CAUSE_BOOT, wdt_boot, status_due = 1, n_joints;
static uint32_t ticks, since, good, bad, rearms, twi_errors, tick_max_cycles;

/* ---- PWM outputs (timer counts of 0.5 us) ---- */
static uint16_t out[PWM_N_CHANNELS] = {PULSE_ESC_IDLE, PULSE_NEUTRAL, PULSE_NEUTRAL, PULSE_NEUTRAL, PULSE_NEUTRAL};
static uint16_t written[PWM_N_CHANNELS];
static uint8_t pwm_dirty;
static uint16_t esc_target = PULSE_ESC_IDLE, esc_cap = PULSE_ESC_IDLE;

static volatile uint8_t tick_pending, window_open;

ISR(TIMER3_COMPB_vect) { tick_pending = 1; }
ISR(TIMER3_OVF_vect) { window_open = 0; } /* a new PWM period began: wait for its tick */

static void pwm_write_ocr(void) {
    OCR3C = out[0] - 1; /* esc, D3 */
    OCR3A = out[1] - 1; /* collective, D5 */
    OCR4A = out[2] - 1; /* lateral, D6 */
    OCR4B = out[3] - 1; /* longitudinal, D7 */
    OCR4C = out[4] - 1; /* tail, D8 */
    memcpy(written, out, sizeof(out));
    pwm_dirty = 0;
}

/* Outputs are written after the period's tick and before its end, so each value goes out
 * whole in the next period (the hardware double-buffers OCRnx in fast PWM; simavr does not,
 * so the window also keeps the simulated pins glitch-free). */
static void pwm_try_apply(void) {
    if (!pwm_dirty) return;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        uint16_t t = TCNT3;
        if (window_open && t >= APPLY_MIN_TCNT && t < APPLY_MAX_TCNT) pwm_write_ocr();
    }
}

static void pwm_init(void) {
    PORTE &= (uint8_t)~(_BV(PE3) | _BV(PE5));
    PORTH &= (uint8_t)~(_BV(PH3) | _BV(PH4) | _BV(PH5));
    DDRE |= _BV(PE3) | _BV(PE5);
    DDRH |= _BV(PH3) | _BV(PH4) | _BV(PH5);
    ICR3 = PWM_TOP;
    ICR4 = PWM_TOP;
    pwm_write_ocr();
    OCR3B = TICK_OCR;
    /* fast PWM, TOP = ICRn (mode 14), clear on compare / set at BOTTOM */
    TCCR3A = _BV(COM3A1) | _BV(COM3C1) | _BV(WGM31);
    TCCR4A = _BV(COM4A1) | _BV(COM4B1) | _BV(COM4C1) | _BV(WGM41);
    TIMSK3 = _BV(OCIE3B) | _BV(TOIE3);
    GTCCR = _BV(TSM) | _BV(PSRSYNC); /* hold the prescaler: start both timers together */
    TCNT3 = 0;
    TCNT4 = 0;
    TCCR3B = _BV(WGM33) | _BV(WGM32) | _BV(CS31); /* prescaler 8 */
    TCCR4B = _BV(WGM43) | _BV(WGM42) | _BV(CS41);
    GTCCR = 0;
}

/* ---- ADC: A0..A2, AVcc reference, 125 kHz ADC clock ---- */
static void adc_init(void) {
    ADMUX = _BV(REFS0);
    ADCSRB = 0;
    ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);
}

static uint16_t adc_read(uint8_t ch) {
    ADMUX = _BV(REFS0) | (ch & 0x07);
    ADCSRA |= _BV(ADSC);
    uint16_t n = 0;
    while ((ADCSRA & _BV(ADSC)) && ++n < ADC_SPIN_MAX) {
    }
    return ADC;
}

/* ---- lines to the host ---- */
static char *put_u32(char *p, uint32_t v) {
    ultoa(v, p, 10);
    return p + strlen(p);
}

static char *put_kv(char *p, const char *key, uint32_t v) {
    *p++ = ' ';
    strcpy(p, key);
    p += strlen(key);
    *p++ = '=';
    return put_u32(p, v);
}

static char *put_ks(char *p, const char *key, const char *v) {
    *p++ = ' ';
    strcpy(p, key);
    p += strlen(key);
    *p++ = '=';
    strcpy(p, v);
    return p + strlen(v);
}

static void send_status(void) {
    char buf[200];
    uint32_t rx_ovf;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { rx_ovf = uart_rx_overflows; }
    strcpy(buf, "#STATUS");
    char *p = buf + 7;
    p = put_kv(p, "t", ticks);
    p = put_ks(p, "state", state == ST_ARMED ? "armed" : "latched");
    p = put_kv(p, "since", since);
    p = put_kv(p, "good", good);
    p = put_kv(p, "bad", bad);
    p = put_kv(p, "rearms", rearms);
    p = put_kv(p, "wdt", wdt_boot);
    p = put_kv(p, "esc_us", written[0] / 2);
    p = put_ks(p, "cause", cause_name[cause]);
    p = put_kv(p, "tick_max", tick_max_cycles);
    p = put_kv(p, "twi_err", twi_errors);
    p = put_kv(p, "rx_ovf", rx_ovf);
    p = put_kv(p, "tx_drop", uart_tx_dropped);
    *p++ = '\n';
    *p = 0;
    uart_puts(buf);
}

/* ---- board state machine ---- */
/* Called from the tick (2.5 ms into a period: every pulse has ended). The safe values are
 * written and the PWM period restarts at once, so the safe pulses start within ~10 us instead
 * of at the next period (one short frame of ~2.5 ms; servos and ESCs take frame gaps of a few
 * ms). Both timers restart together (prescaler held by TSM on the hardware). */
static void latch(uint8_t why) {
    state = ST_LATCHED;
    cause = why;
    out[0] = PULSE_ESC_IDLE;
    for (uint8_t i = 1; i < PWM_N_CHANNELS; i++) out[i] = PULSE_NEUTRAL;
    esc_target = esc_cap = PULSE_ESC_IDLE;
    status_due = 1;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        pwm_write_ocr();
        GTCCR = _BV(TSM) | _BV(PSRSYNC);
        TCNT3 = PWM_TOP - LATCH_RESTART_COUNTS;
        TCNT4 = PWM_TOP - LATCH_RESTART_COUNTS;
        GTCCR = 0;
    }
}

static void arm(void) {
    rearms++;
    state = ST_ARMED;
    cause = CAUSE_NONE;
    since = 0;
    out[0] = esc_target = esc_cap = PULSE_ESC_IDLE; /* ESC at idle; servos stay where they are */
    pwm_dirty = 1;
    status_due = 1;
}

/* percent field hundredths (0..9999) -> counts: 1000 us + 10 us per percent, 0.5 us steps */
static uint16_t pulse_counts(uint16_t hundredths) { return (uint16_t)(PULSE_MIN + (hundredths + 2U) / 5U); }

static void on_command(const uint16_t h[PWM_N_CHANNELS]) {
    good++;
    since = 0;
    if (state != ST_ARMED) return; /* counted, not acted on */
    for (uint8_t i = 1; i < PWM_N_CHANNELS; i++) out[i] = pulse_counts(h[i]);
    esc_target = pulse_counts(h[0]);
    out[0] = esc_target < esc_cap ? esc_target : esc_cap; /* falls at once, rises by the slew */
    pwm_dirty = 1;
}

static uint8_t is_digit(char c) { return c >= '0' && c <= '9'; }

/* five "dd.dd" fields, no separator */
static uint8_t parse_command(const char *s, uint8_t len, uint16_t h[PWM_N_CHANNELS]) {
    if (len != 5 * PWM_N_CHANNELS) return 0;
    for (uint8_t i = 0; i < PWM_N_CHANNELS; i++, s += 5) {
        if (!is_digit(s[0]) || !is_digit(s[1]) || s[2] != '.' || !is_digit(s[3]) || !is_digit(s[4])) return 0;
        h[i] = (uint16_t)((s[0] - '0') * 1000 + (s[1] - '0') * 100 + (s[3] - '0') * 10 + (s[4] - '0'));
    }
    return 1;
}

static void handle_line(char *s, uint8_t len) {
    uint16_t h[PWM_N_CHANNELS];
    if (len && s[len - 1] == '\r') s[--len] = 0;
    if (parse_command(s, len, h)) {
        on_command(h);
    } else if (len == 4 && memcmp(s, "#ARM", 4) == 0) {
        arm();
    } else if (len >= 8 && memcmp(s, "#JOINTS ", 8) == 0) {
        if (len == 9 && s[8] >= '0' && s[8] <= '0' + ADC_N_JOINTS) {
            n_joints = (uint8_t)(s[8] - '0');
            char r[] = "#OK JOINTS n\n";
            r[11] = s[8];
            uart_puts(r);
        } else {
            bad++;
            uart_puts("#ERR JOINTS wants one digit 0..3\n");
        }
#ifdef HELI_DEBUG_HANG
    } else if (len == 5 && memcmp(s, "#HANG", 5) == 0) {
        cli(); /* debug build only: spin with interrupts off, only the WDT recovers */
        for (;;) {
        }
#endif
    } else {
        bad++;
    }
}

static char line[LINE_MAX + 1];
static uint8_t line_len, line_overlong;

static void feed(uint8_t c) {
    if (c == '\n') {
        if (line_overlong) {
            bad++;
        } else {
            line[line_len] = 0;
            handle_line(line, line_len);
        }
        line_len = 0;
        line_overlong = 0;
    } else if (!line_overlong) {
        if (line_len >= LINE_MAX)
            line_overlong = 1;
        else
            line[line_len++] = (char)c;
    }
}

/* ---- the 50 Hz tick ---- */
static int16_t raw[9];

static void tick(void) {
    wdt_reset();
    ticks++;
    if (since != 0xFFFFFFFFUL) since++;
    if (state == ST_ARMED && since >= CMD_TIMEOUT_TICKS) latch(CAUSE_TIMEOUT);
    if (state == ST_ARMED) {
        /* written[0] is the ESC pulse of this period: the next may be at most one slew higher */
        esc_cap = (uint16_t)(written[0] + ESC_SLEW_COUNTS);
        if (esc_cap > PULSE_MAX) esc_cap = PULSE_MAX;
        uint16_t want = esc_target < esc_cap ? esc_target : esc_cap;
        if (want != out[0]) {
            out[0] = want;
            pwm_dirty = 1;
        }
    }
    window_open = 1;
    pwm_try_apply();

    uint8_t ok = sensors_read(raw);
    if (ok != (SEN_ADXL | SEN_ITG | SEN_HMC)) twi_errors++;

    char buf[96];
    char *p = buf;
    for (uint8_t i = 0; i < 9; i++) {
        utoa((uint16_t)raw[i], p, 10); /* Arduino %u: two's complement as 0..65535 */
        p += strlen(p);
        *p++ = ',';
    }
    for (uint8_t j = 0; j < n_joints; j++) {
        utoa(adc_read(j), p, 10);
        p += strlen(p);
        *p++ = ',';
    }
    p[-1] = '\n';
    *p = 0;
    uart_puts(buf);

    if (status_due || ticks % STATUS_EVERY_TICKS == 0) {
        status_due = 0;
        send_status();
    }
    uint16_t t = TCNT3;
    uint32_t cyc = (uint32_t)(t - TICK_OCR) * PWM_PRESCALER; /* tick event -> work done */
    if (t >= TICK_OCR && cyc > tick_max_cycles) tick_max_cycles = cyc;
}

static const char *reset_name(uint8_t m) {
    if (m & _BV(PORF)) return "por";
    if (m & _BV(WDRF)) return "wdt";
    if (m & _BV(BORF)) return "bor";
    if (m & _BV(EXTRF)) return "ext";
    return "por";
}

int main(void) {
    uint8_t m = mcusr_at_boot;
    wdt_boot = (m & _BV(WDRF)) && !(m & _BV(PORF));
    if (wdt_boot) cause = CAUSE_WDT;
    pwm_init(); /* safe pulses first: servos 1500 us, ESC 1000 us */
    wdt_enable(WDTO_120MS);
    uart_init();
    adc_init();
    twi_init();
    sei();
    char buf[100];
    strcpy(buf, "#HELI_RIG fw=" FW_BUILD " mcu=atmega2560 f_cpu=16000000 proto=1 reset=");
    strcat(buf, reset_name(m));
    strcat(buf, "\n");
    uart_puts(buf);
    uint8_t sen = sensors_init();
    strcpy(buf, "#SENSORS adxl345=");
    strcat(buf, (sen & SEN_ADXL) ? "ok" : "missing");
    strcat(buf, " itg3200=");
    strcat(buf, (sen & SEN_ITG) ? "ok" : "missing");
    strcat(buf, " hmc5843=");
    strcat(buf, (sen & SEN_HMC) ? "ok" : "missing");
    strcat(buf, "\n");
    uart_puts(buf);
    wdt_reset();

    set_sleep_mode(SLEEP_MODE_IDLE);
    for (;;) {
        int16_t c;
        while ((c = uart_getc()) >= 0) feed((uint8_t)c);
        if (tick_pending) {
            tick_pending = 0;
            tick();
        }
        pwm_try_apply();
        cli();
        if (!tick_pending && !uart_rx_pending()) {
            sleep_enable();
            sei();
            sleep_cpu(); /* any interrupt (UART, tick, period start) wakes the loop */
            sleep_disable();
        }
        sei();
    }
}
