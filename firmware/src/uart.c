#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <string.h>
#include <util/atomic.h>

#include "config.h"

#define RX_SIZE 256  /* uint8_t indices wrap by themselves */
#define TX_SIZE 512  /* power of two, uint16_t indices */

static volatile uint8_t rx_buf[RX_SIZE];
static volatile uint8_t rx_head, rx_tail;
static volatile uint8_t tx_buf[TX_SIZE];
static volatile uint16_t tx_head, tx_tail;
volatile uint32_t uart_rx_overflows;
volatile uint32_t uart_tx_dropped;

void uart_init(void) {
    /* U2X: UBRR = F_CPU / (8 * baud) - 1 = 16 (115200: +2.1 %, as the Arduino core) */
    UCSR0A = _BV(U2X0);
    UBRR0 = (uint16_t)(F_CPU / (8UL * UART_BAUD) - 1UL);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

ISR(USART0_RX_vect) {
    uint8_t c = UDR0;
    uint8_t next = (uint8_t)(rx_head + 1);
    if (next == rx_tail) {
        uart_rx_overflows++;
        return;
    }
    rx_buf[rx_head] = c;
    rx_head = next;
}

ISR(USART0_UDRE_vect) {
    if (tx_head == tx_tail) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[tx_tail];
    tx_tail = (uint16_t)((tx_tail + 1) & (TX_SIZE - 1));
}

int16_t uart_getc(void) {
    if (rx_head == rx_tail) return -1;
    uint8_t c = rx_buf[rx_tail];
    rx_tail = (uint8_t)(rx_tail + 1);
    return c;
}

uint8_t uart_rx_pending(void) { return rx_head != rx_tail; }

uint8_t uart_puts(const char *s) {
    uint16_t n = (uint16_t)strlen(s), h, used;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        h = tx_head;
        used = (uint16_t)((h - tx_tail) & (TX_SIZE - 1));
    }
    if (used + n > TX_SIZE - 1) {
        uart_tx_dropped++;
        return 0;
    }
    while (*s) {
        tx_buf[h] = (uint8_t)*s++;
        h = (uint16_t)((h + 1) & (TX_SIZE - 1));
    }
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        tx_head = h;  /* the ISR sees the whole line or none of it */
        UCSR0B |= _BV(UDRIE0);
    }
    return 1;
}
