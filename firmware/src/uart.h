/* UART0, 115200 8N1: RX and TX interrupt-driven through ring buffers (never blocks). */
#ifndef HELI_UART_H
#define HELI_UART_H
#include <stdint.h>

void uart_init(void);
/* next received byte, or -1 when none */
int16_t uart_getc(void);
/* queue a whole string; returns 0 and drops it (counted) when the TX ring lacks room */
uint8_t uart_puts(const char *s);
uint8_t uart_rx_pending(void);
extern volatile uint32_t uart_rx_overflows;  /* bytes lost: RX ring full */
extern volatile uint32_t uart_tx_dropped;    /* lines dropped: TX ring full */
#endif
