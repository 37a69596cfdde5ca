/* Independent check of the rig firmware in simavr, written against firmware/README.md only
 * (wire protocol + pin map), without the project's harness shim or Python wrapper.
 *
 *   independent_check ELF silence|garbage
 *
 * Sends "#ARM", then a command line (five "dd.dd" fields, wire order esc, collective, lateral,
 * longitudinal, tail) every 20 ms for 0.5 s, then silence or garbage lines every 20 ms, then
 * the same commands again without "#ARM". Reads the pulses on D3 (PE5), D5 (PE3), D6 (PH3),
 * D7 (PH4), D8 (PH5) and prints key=value lines (times in us of AVR time).
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_extint.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"

#define FREQ 16000000ULL
#define US(c) ((double)(c) * 1e6 / FREQ)
#define MAX_EDGES 200000

static avr_t *avr;
static const char ports[5] = {'E', 'E', 'H', 'H', 'H'};
static const int bits[5] = {5, 3, 3, 4, 5};
static uint64_t e_cyc[MAX_EDGES];
static int e_ch[MAX_EDGES], e_lvl[MAX_EDGES], n_edges;
static int level[5];

static char tx[4096];
static int tx_len, tx_pos, uart_full;
static uint64_t next_byte, last_cmd_end;
static int cmd_in_flight;

static void pin_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    int ch = (int)(intptr_t)param, l = (int)(value & 1);
    if (l == level[ch] || n_edges >= MAX_EDGES) return;
    level[ch] = l;
    e_cyc[n_edges] = avr->cycle;
    e_ch[n_edges] = ch;
    e_lvl[n_edges++] = l;
}

static void xoff_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    uart_full = value != 0;
}

static void xon_cb(avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    if (value) uart_full = 0;
}

static void quiet(avr_t *a, avr_cycle_count_t n) {
    (void)a;
    (void)n;
}

static void send(const char *s, int is_cmd) {
    int n = (int)strlen(s);
    memcpy(tx + tx_len, s, (size_t)n);
    tx_len += n;
    cmd_in_flight = is_cmd;
}

/* run until cycle `until`, putting queued bytes on the wire at 115200 baud (10 bits) */
static void run_until(uint64_t until, avr_irq_t *uart_in) {
    while (avr->cycle < until) {
        if (tx_pos < tx_len && avr->cycle >= next_byte && !uart_full) {
            avr_raise_irq(uart_in, (uint8_t)tx[tx_pos++]);
            next_byte = avr->cycle + FREQ * 10 / 115200;
            if (tx_pos == tx_len) {
                if (cmd_in_flight) last_cmd_end = avr->cycle;
                tx_pos = tx_len = 0;
            }
        }
        int st = avr_run(avr);
        if (st == cpu_Done || st == cpu_Crashed) {
            printf("error=cpu_stopped\n");
            exit(1);
        }
    }
}

/* widths (us) of the five pulses of the first period whose ch0 rise is after `after` */
static int period_after(uint64_t after, double w[5], uint64_t *rise0) {
    uint64_t rise[5] = {0};
    int have[5] = {0}, done[5] = {0}, start = -1;
    for (int i = 0; i < n_edges; i++)
        if (e_ch[i] == 0 && e_lvl[i] == 1 && e_cyc[i] > after) {
            start = i;
            break;
        }
    if (start < 0) return 0;
    for (int i = start; i < n_edges; i++) {
        int ch = e_ch[i];
        if (e_lvl[i] == 1 && !have[ch] && e_cyc[i] + 1600 >= e_cyc[start]) {
            have[ch] = 1;
            rise[ch] = e_cyc[i];
        } else if (e_lvl[i] == 0 && have[ch] && !done[ch]) {
            done[ch] = 1;
            w[ch] = US(e_cyc[i] - rise[ch]);
        }
    }
    for (int ch = 1; ch < 5; ch++)
        if (!done[ch]) return 0;
    *rise0 = e_cyc[start];
    return 1;
}

static int is_safe(const double w[5]) {
    if (w[0] < 999.0 || w[0] > 1001.0) return 0;
    for (int ch = 1; ch < 5; ch++)
        if (w[ch] < 1499.0 || w[ch] > 1501.0) return 0;
    return 1;
}

int main(int argc, char **argv) {
    if (argc != 3 || (strcmp(argv[2], "silence") && strcmp(argv[2], "garbage"))) {
        fprintf(stderr, "usage: %s ELF silence|garbage\n", argv[0]);
        return 2;
    }
    elf_firmware_t fw;
    memset(&fw, 0, sizeof(fw));
    if (elf_read_firmware(argv[1], &fw)) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    strcpy(fw.mmcu, "atmega2560");
    fw.frequency = FREQ;
    avr = avr_make_mcu_by_name("atmega2560");
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    avr->sleep = quiet; /* no wall-clock pacing */
    for (uint8_t i = 0; i < 8; i++) avr_extint_set_strict_lvl_trig(avr, i, 0);
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_t *uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), xoff_cb, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), xon_cb, NULL);
    for (int ch = 0; ch < 5; ch++)
        avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(ports[ch]), bits[ch]), pin_cb, (void *)(intptr_t)ch);

    const uint64_t P = FREQ / 50; /* 20 ms */
    const char *cmd = "25.0040.0060.0070.0080.00\n";
    run_until(3 * P, uart_in);
    send("#ARM\n", 0);
    run_until(4 * P, uart_in);
    for (int k = 0; k < 25; k++) {
        send(cmd, 1);
        run_until((5 + (uint64_t)k) * P + P / 3, uart_in);
    }
    uint64_t last = last_cmd_end, t = avr->cycle;
    cmd_in_flight = 0;
    for (int k = 0; k < 15; k++) {
        if (!strcmp(argv[2], "garbage")) send(k % 2 ? "25.0040.0060.0070.0080.0\n" : "garbage,not,a,command\n", 0);
        run_until(t + (uint64_t)(k + 1) * P, uart_in);
    }
    double w[5];
    uint64_t r0, scan = 0;
    if (period_after(last - 3 * P, w, &r0))
        printf("armed_us=%.1f,%.1f,%.1f,%.1f,%.1f\n", w[0], w[1], w[2], w[3], w[4]);
    printf("last_cmd_us=%.1f\n", US(last));
    /* first period after the last command from which all periods are safe */
    uint64_t first_safe = 0;
    double first_safe_fall = 0;
    scan = last;
    while (period_after(scan, w, &r0)) {
        if (!is_safe(w)) {
            first_safe = 0;
        } else if (!first_safe) {
            first_safe = r0;
            first_safe_fall = US(r0) + w[1]; /* end of the longest (1500 us) pulse */
        }
        scan = r0 + 1;
    }
    if (first_safe) printf("safe_fall_us=%.1f\n", first_safe_fall);
    /* the host comes back without #ARM: the outputs must stay safe */
    uint64_t back = avr->cycle;
    for (int k = 0; k < 10; k++) {
        send(cmd, 1);
        run_until(back + (uint64_t)(k + 1) * P, uart_in);
    }
    int latched = 1, periods = 0;
    scan = back;
    while (period_after(scan, w, &r0)) {
        periods++;
        if (!is_safe(w)) latched = 0;
        scan = r0 + 1;
    }
    printf("latched_after_return=%d periods=%d\n", latched && periods > 5, periods);
    return 0;
}
