/* libheli_simavr.so: the heli rig firmware (.elf) in simavr, cycle by cycle, for Python (ctypes).
 *
 * - loads the .elf as an atmega2560 at 16 MHz; no wall-clock pacing (avr->sleep is a no-op,
 *   AVR_UART_FLAG_POLL_SLEEP and AVR_UART_FLAG_STDIO are cleared): hb_run_cycles(n) runs n
 *   AVR cycles as fast as the host can;
 * - UART0: host -> board bytes are queued and fed one per byte time of a 115200 baud wire,
 *   held while simavr signals XOFF (its 64-byte input FIFO is full); board -> host bytes are
 *   collected with their cycle stamps;
 * - PWM pins (firmware/src/pins.h): every edge with its cycle stamp into a ring, and the last
 *   complete high pulse per channel;
 * - TWI slave models of the SEN-10724 (ADXL345 0x53, ITG-3200 0x68, HMC5843 0x1E): a register
 *   file each, pointer set by the first written byte, auto-increment on reads and writes;
 * - ADC inputs in millivolts (AVcc = 5 V);
 * - a WDT reset (simavr resets the core) is counted; the harness re-arms its own cycle timers,
 *   and a PWM pin that was high is pulled low at the reset (the pins float as inputs while the
 *   AVR is in reset; the servo and ESC inputs see low).
 * Also: CPU busy cycles (not sleeping) per 20 ms window, for the load figures.
 */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_adc.h"
#include "avr_extint.h"
#include "avr_ioport.h"
#include "avr_twi.h"
#include "avr_uart.h"
#include "pins.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"

#define HB_F_CPU 16000000UL
#define HB_WIRE_BAUD 115200UL
#define HB_CYCLES_PER_BYTE ((HB_F_CPU * 10UL + HB_WIRE_BAUD / 2) / HB_WIRE_BAUD) /* 8N1: 10 bits */
#define HB_BUSY_WINDOW 320000ULL                                                  /* 20 ms */

#define IN_CAP (1u << 16)
#define OUT_CAP (1u << 18)
#define EDGE_CAP (1u << 16)
#define N_TWI 3

typedef struct {
    uint8_t addr; /* 7-bit */
    uint8_t regs[256];
    uint8_t ptr;
} twi_dev_t;

typedef struct hb hb_t;

typedef struct {
    hb_t *hb;
    int ch;
} pin_ctx_t;

struct hb {
    avr_t *avr;
    elf_firmware_t fw;
    void (*core_reset)(struct avr_t *avr);
    int ready;

    /* UART host -> board */
    avr_irq_t *uart_in;
    uint8_t in_q[IN_CAP];
    uint32_t in_head, in_tail; /* free-running, masked */
    int xoff, feeder_active;
    /* UART board -> host */
    uint8_t out_b[OUT_CAP];
    uint64_t out_c[OUT_CAP];
    uint32_t out_head, out_tail;
    uint64_t out_dropped;

    /* PWM pins */
    pin_ctx_t pin_ctx[PWM_N_CHANNELS];
    avr_irq_t *pin_irq[PWM_N_CHANNELS];
    uint8_t level[PWM_N_CHANNELS];
    uint64_t rise[PWM_N_CHANNELS], pulse[PWM_N_CHANNELS], last_edge[PWM_N_CHANNELS];
    uint64_t e_cycle[EDGE_CAP];
    uint8_t e_ch[EDGE_CAP], e_level[EDGE_CAP];
    uint32_t e_head, e_tail;
    uint64_t edges_dropped;

    /* TWI */
    avr_irq_t *twi_irq; /* our pair: [0] to the AVR (TWI_IRQ_INPUT), [1] from it */
    twi_dev_t twi[N_TWI];
    int twi_sel, twi_want_ptr;

    /* ADC */
    avr_irq_t *adc_irq[ADC_N_JOINTS];

    /* reset, load */
    uint32_t reset_count;
    uint64_t last_reset_cycle;
    uint64_t stop_target;
    uint64_t busy_window, busy_cur, busy_max, busy_total;
};

/* simavr's messages: errors only (the default logger also prints "Loaded ... .text") */
static void quiet_logger(avr_t *avr, const int level, const char *format, va_list ap) {
    (void)avr;
    if (level <= LOG_ERROR) vfprintf(stderr, format, ap);
}

static void no_sleep(avr_t *avr, avr_cycle_count_t how_long) {
    (void)avr;
    (void)how_long;
}

/* ---------------- UART ---------------- */
static avr_cycle_count_t feeder(avr_t *avr, avr_cycle_count_t when, void *param) {
    (void)avr;
    hb_t *h = param;
    if (h->in_head == h->in_tail) {
        h->feeder_active = 0;
        return 0;
    }
    if (!h->xoff) {
        uint8_t b = h->in_q[h->in_tail & (IN_CAP - 1)];
        h->in_tail++;
        avr_raise_irq(h->uart_in, b);
    }
    return when + HB_CYCLES_PER_BYTE;
}

static void start_feeder(hb_t *h) {
    if (!h->feeder_active && h->in_head != h->in_tail) {
        h->feeder_active = 1;
        avr_cycle_timer_register(h->avr, 1, feeder, h);
    }
}

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    hb_t *h = param;
    if (h->out_head - h->out_tail >= OUT_CAP) { /* full: drop the oldest */
        h->out_tail++;
        h->out_dropped++;
    }
    uint32_t i = h->out_head & (OUT_CAP - 1);
    h->out_b[i] = (uint8_t)value;
    h->out_c[i] = h->avr->cycle;
    h->out_head++;
}

static void uart_xon_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    hb_t *h = param;
    if (value) h->xoff = 0;
}

static void uart_xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    hb_t *h = param;
    h->xoff = value ? 1 : 0;
}

/* ---------------- PWM pins ---------------- */
static void record_edge(hb_t *h, int ch, int level) {
    uint64_t c = h->avr->cycle;
    if (level == h->level[ch]) return;
    h->level[ch] = (uint8_t)level;
    if (level)
        h->rise[ch] = c;
    else if (h->rise[ch] != UINT64_MAX)
        h->pulse[ch] = c - h->rise[ch];
    h->last_edge[ch] = c;
    if (h->e_head - h->e_tail >= EDGE_CAP) {
        h->e_tail++;
        h->edges_dropped++;
    }
    uint32_t i = h->e_head & (EDGE_CAP - 1);
    h->e_cycle[i] = c;
    h->e_ch[i] = (uint8_t)ch;
    h->e_level[i] = (uint8_t)level;
    h->e_head++;
}

static void pin_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    pin_ctx_t *p = param;
    record_edge(p->hb, p->ch, (int)(value & 1));
}

/* ---------------- TWI slaves ---------------- */
static void twi_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    hb_t *h = param;
    avr_twi_msg_irq_t v;
    v.u.v = value;
    uint8_t msg = v.u.twi.msg, addr = v.u.twi.addr;
    if (msg & TWI_COND_STOP) h->twi_sel = -1;
    if (msg & TWI_COND_START) {
        h->twi_sel = -1;
        for (int i = 0; i < N_TWI; i++) {
            if (h->twi[i].addr == (addr >> 1)) {
                h->twi_sel = i;
                h->twi_want_ptr = !(addr & 1);
                avr_raise_irq(h->twi_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
            }
        }
    }
    if (h->twi_sel < 0) return;
    twi_dev_t *d = &h->twi[h->twi_sel];
    if (msg & TWI_COND_WRITE) {
        avr_raise_irq(h->twi_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
        if (h->twi_want_ptr) {
            d->ptr = v.u.twi.data;
            h->twi_want_ptr = 0;
        } else {
            d->regs[d->ptr++] = v.u.twi.data;
        }
    }
    if (msg & TWI_COND_READ) {
        uint8_t data = d->regs[d->ptr++];
        avr_raise_irq(h->twi_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, addr, data));
    }
}

static void twi_defaults(hb_t *h) {
    memset(h->twi, 0, sizeof(h->twi));
    h->twi[0].addr = ADXL345_ADDR;
    h->twi[0].regs[0x00] = 0xE5; /* DEVID */
    h->twi[1].addr = ITG3200_ADDR;
    h->twi[1].regs[0x00] = 0x68; /* WHO_AM_I */
    h->twi[2].addr = HMC5843_ADDR;
    h->twi[2].regs[0x0A] = 'H'; /* identification A..C */
    h->twi[2].regs[0x0B] = '4';
    h->twi[2].regs[0x0C] = '3';
    h->twi_sel = -1;
}

/* ---------------- reset, run ---------------- */
static avr_cycle_count_t stop_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
    (void)avr;
    (void)when;
    (void)param;
    return 0; /* only bounds the sleep jump of the core at the run's end */
}

static void on_core_reset(struct avr_t *avr) {
    hb_t *h = avr->custom.data;
    if (!h) return;
    if (h->core_reset) h->core_reset(avr);
    if (!h->ready) return;
    h->reset_count++;
    h->last_reset_cycle = avr->cycle;
    /* the core reset dropped every cycle timer, ours too */
    h->feeder_active = 0;
    h->xoff = 0;
    start_feeder(h);
    if (h->stop_target > avr->cycle) avr_cycle_timer_register(avr, h->stop_target - avr->cycle, stop_timer, h);
    for (int ch = 0; ch < PWM_N_CHANNELS; ch++)
        if (h->level[ch]) avr_raise_irq(h->pin_irq[ch], 0);
    h->twi_sel = -1;
}

hb_t *hb_open(const char *elf_path, char *err, int err_len) {
    hb_t *h = calloc(1, sizeof(*h));
    if (!h) {
        snprintf(err, (size_t)err_len, "out of memory");
        return NULL;
    }
    avr_global_logger_set(quiet_logger);
    if (elf_read_firmware(elf_path, &h->fw) != 0) {
        snprintf(err, (size_t)err_len, "cannot read firmware %s", elf_path);
        free(h);
        return NULL;
    }
    strcpy(h->fw.mmcu, "atmega2560");
    h->fw.frequency = HB_F_CPU;
    h->fw.vcc = h->fw.avcc = h->fw.aref = 5000;
    avr_t *avr = avr_make_mcu_by_name("atmega2560");
    if (!avr) {
        snprintf(err, (size_t)err_len, "simavr has no atmega2560 core");
        free(h);
        return NULL;
    }
    h->avr = avr;
    avr_init(avr);
    avr->log = 0;
    avr_load_firmware(avr, &h->fw);
    avr->frequency = HB_F_CPU;
    avr->vcc = avr->avcc = avr->aref = 5000;
    avr->log = 0;
    avr->sleep = no_sleep; /* no wall-clock pacing while the firmware sleeps */
    /* INT5 is PE5 (the ESC pin) and INT0/1 the TWI pins: with the default ISC (low level)
     * simavr polls a low INTn pin every cycle even with the interrupt off; treat the level
     * mode as an edge (the firmware uses no external interrupt). Costs 10x speed otherwise. */
    for (uint8_t i = 0; i < 8; i++) avr_extint_set_strict_lvl_trig(avr, i, 0);
    avr->custom.data = h;
    h->core_reset = avr->reset;
    avr->reset = on_core_reset;

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    h->uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_hook, h);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon_hook, h);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff_hook, h);

    static const char ports[PWM_N_CHANNELS] = PWM_PORTS;
    static const int bits[PWM_N_CHANNELS] = PWM_BITS;
    for (int ch = 0; ch < PWM_N_CHANNELS; ch++) {
        h->pin_ctx[ch].hb = h;
        h->pin_ctx[ch].ch = ch;
        h->rise[ch] = UINT64_MAX;
        h->pin_irq[ch] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(ports[ch]), bits[ch]);
        if (!h->pin_irq[ch]) {
            snprintf(err, (size_t)err_len, "no IRQ for pin P%c%d", ports[ch], bits[ch]);
            avr_terminate(avr);
            free(h);
            return NULL;
        }
        avr_irq_register_notify(h->pin_irq[ch], pin_hook, &h->pin_ctx[ch]);
    }

    twi_defaults(h);
    static const char *twi_names[2] = {"8>heli.twi.out", "32<heli.twi.in"};
    h->twi_irq = avr_alloc_irq(&avr->irq_pool, 0, 2, twi_names);
    avr_irq_register_notify(h->twi_irq + TWI_IRQ_OUTPUT, twi_hook, h);
    avr_connect_irq(h->twi_irq + TWI_IRQ_INPUT, avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
    avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), h->twi_irq + TWI_IRQ_OUTPUT);

    for (int j = 0; j < ADC_N_JOINTS; j++) h->adc_irq[j] = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + j);
    for (int j = 0; j < ADC_N_JOINTS; j++) avr_raise_irq(h->adc_irq[j], 2500);
    h->ready = 1;
    return h;
}

void hb_close(hb_t *h) {
    if (!h) return;
    avr_terminate(h->avr);
    free(h->avr);
    free(h);
}

static void busy_add(hb_t *h, uint64_t c0, uint64_t cycles) {
    uint64_t w = c0 / HB_BUSY_WINDOW;
    if (w != h->busy_window) {
        if (h->busy_cur > h->busy_max) h->busy_max = h->busy_cur;
        h->busy_window = w;
        h->busy_cur = 0;
    }
    h->busy_cur += cycles;
    h->busy_total += cycles;
}

/* run n cycles (a little more when an instruction or the core's sleep step ends past the
 * target); returns the cycles run. Returns early when the core stopped (cpu_Done/Crashed). */
uint64_t hb_run_cycles(hb_t *h, uint64_t n) {
    avr_t *avr = h->avr;
    uint64_t start = avr->cycle, target = start + n;
    if (n == 0) return 0;
    h->stop_target = target;
    avr_cycle_timer_register(avr, n, stop_timer, h);
    while (avr->cycle < target) {
        int st = avr->state;
        uint64_t c0 = avr->cycle;
        int r = avr_run(avr);
        if (st == cpu_Running) busy_add(h, c0, r == cpu_Sleeping ? 1 : avr->cycle - c0);
        if (r == cpu_Done || r == cpu_Crashed) break;
    }
    h->stop_target = 0;
    return avr->cycle - start;
}

uint64_t hb_cycle(hb_t *h) { return h->avr->cycle; }
int hb_state(hb_t *h) { return h->avr->state; }
int hb_n_channels(void) { return PWM_N_CHANNELS; }

int hb_pwm_pin(int ch, char *port, int *bit, int *arduino) {
    static const char ports[PWM_N_CHANNELS] = PWM_PORTS;
    static const int bits[PWM_N_CHANNELS] = PWM_BITS;
    static const int ard[PWM_N_CHANNELS] = PWM_ARDUINO_PINS;
    if (ch < 0 || ch >= PWM_N_CHANNELS) return -1;
    *port = ports[ch];
    *bit = bits[ch];
    *arduino = ard[ch];
    return 0;
}

/* queue host -> board bytes; returns how many were accepted (the queue holds 64 KiB) */
int hb_uart_write(hb_t *h, const uint8_t *data, int n) {
    int k = 0;
    while (k < n && h->in_head - h->in_tail < IN_CAP) {
        h->in_q[h->in_head & (IN_CAP - 1)] = data[k++];
        h->in_head++;
    }
    start_feeder(h);
    return k;
}

int hb_uart_pending(hb_t *h) { return (int)(h->in_head - h->in_tail); }

/* drain board -> host bytes (and their cycle stamps when stamps != NULL) */
int hb_uart_read(hb_t *h, uint8_t *buf, uint64_t *stamps, int max) {
    int k = 0;
    while (k < max && h->out_tail != h->out_head) {
        uint32_t i = h->out_tail & (OUT_CAP - 1);
        buf[k] = h->out_b[i];
        if (stamps) stamps[k] = h->out_c[i];
        k++;
        h->out_tail++;
    }
    return k;
}

uint64_t hb_uart_dropped(hb_t *h) { return h->out_dropped; }

int hb_edges(hb_t *h, uint64_t *cycles, uint8_t *ch, uint8_t *level, int max) {
    int k = 0;
    while (k < max && h->e_tail != h->e_head) {
        uint32_t i = h->e_tail & (EDGE_CAP - 1);
        cycles[k] = h->e_cycle[i];
        ch[k] = h->e_ch[i];
        level[k] = h->e_level[i];
        k++;
        h->e_tail++;
    }
    return k;
}

uint64_t hb_edges_dropped(hb_t *h) { return h->edges_dropped; }

/* last complete high pulse of a channel in cycles (0 before the first) */
uint64_t hb_pulse_cycles(hb_t *h, int ch) { return (ch >= 0 && ch < PWM_N_CHANNELS) ? h->pulse[ch] : 0; }
uint64_t hb_last_edge_cycle(hb_t *h, int ch) { return (ch >= 0 && ch < PWM_N_CHANNELS) ? h->last_edge[ch] : 0; }
int hb_pin_level(hb_t *h, int ch) { return (ch >= 0 && ch < PWM_N_CHANNELS) ? h->level[ch] : -1; }

/* raw: ax ay az gx gy gz mx my mz (board axes = each chip's X, Y, Z register order) */
void hb_set_imu_raw(hb_t *h, const int16_t raw[9]) {
    for (int i = 0; i < 3; i++) {
        uint16_t a = (uint16_t)raw[i], g = (uint16_t)raw[3 + i], m = (uint16_t)raw[6 + i];
        h->twi[0].regs[0x32 + 2 * i] = (uint8_t)(a & 0xFF); /* ADXL345 DATAX0.., LSB first */
        h->twi[0].regs[0x33 + 2 * i] = (uint8_t)(a >> 8);
        h->twi[1].regs[0x1D + 2 * i] = (uint8_t)(g >> 8); /* ITG-3200 GYRO_XOUT_H.., MSB first */
        h->twi[1].regs[0x1E + 2 * i] = (uint8_t)(g & 0xFF);
        h->twi[2].regs[0x03 + 2 * i] = (uint8_t)(m >> 8); /* HMC5843 DATA_X_H.., MSB first */
        h->twi[2].regs[0x04 + 2 * i] = (uint8_t)(m & 0xFF);
    }
}

/* register of a TWI slave model (7-bit address), -1 for an unknown address */
int hb_twi_reg(hb_t *h, int addr7, int reg) {
    for (int i = 0; i < N_TWI; i++)
        if (h->twi[i].addr == addr7) return h->twi[i].regs[reg & 0xFF];
    return -1;
}

/* ADC input ch (0..2 = A0..A2) in millivolts */
int hb_set_adc_mv(hb_t *h, int ch, uint32_t mv) {
    if (ch < 0 || ch >= ADC_N_JOINTS) return -1;
    avr_raise_irq(h->adc_irq[ch], mv);
    return 0;
}

uint32_t hb_reset_count(hb_t *h) { return h->reset_count; }
uint64_t hb_last_reset_cycle(hb_t *h) { return h->last_reset_cycle; }

/* CPU busy cycles (not sleeping): max over the completed 20 ms windows, and the total */
uint64_t hb_busy_max(hb_t *h) { return h->busy_max; }
uint64_t hb_busy_total(hb_t *h) { return h->busy_total; }
