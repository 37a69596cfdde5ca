#include "twi.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/twi.h>

#include "config.h"

void twi_init(void) {
    TWSR = 0;  /* prescaler 1 */
    TWBR = TWI_TWBR;
    TWCR = _BV(TWEN);
}

/* Completion of a step is signalled by the TWI interrupt, not by polling TWINT: simavr 1.6
 * keeps TWINT set after the firmware writes 1 to it (its TWI vector is "raise_sticky"), so a
 * TWINT poll would return at once there. The ISR disables itself and leaves TWINT set
 * (written as 0), so the bus stays paused until the next step. Needs interrupts enabled. */
static volatile uint8_t twi_done;

ISR(TWI_vect) {
    twi_done = 1;
    TWCR = _BV(TWEN);
}

/* start the step given by cmd, wait for its completion; returns the status or 0xFF on timeout */
static uint8_t step(uint8_t cmd) {
    twi_done = 0;
    TWCR = cmd | _BV(TWIE);
    uint16_t n = 0;
    while (!twi_done) {
        if (++n > TWI_SPIN_MAX) {
            TWCR = 0;  /* release the bus, re-enable */
            TWCR = _BV(TWEN);
            return 0xFF;
        }
    }
    return TW_STATUS;
}

static void stop(void) {
    TWCR = _BV(TWINT) | _BV(TWEN) | _BV(TWSTO); /* no completion interrupt for a STOP */
    uint16_t n = 0;
    while ((TWCR & _BV(TWSTO)) && ++n < TWI_SPIN_MAX) {
    }
}

static uint8_t start_addr(uint8_t sla_rw) {
    uint8_t st = step(_BV(TWINT) | _BV(TWSTA) | _BV(TWEN));
    if (st != TW_START && st != TW_REP_START) return 0;
    TWDR = sla_rw;
    st = step(_BV(TWINT) | _BV(TWEN));
    /* an ACKed address; simavr 1.6 reports SLA+W ACK as TW_MT_DATA_ACK */
    if (sla_rw & 1) return st == TW_MR_SLA_ACK;
    return st == TW_MT_SLA_ACK || st == TW_MT_DATA_ACK;
}

uint8_t twi_write_reg(uint8_t addr, uint8_t reg, const uint8_t *data, uint8_t len) {
    uint8_t ok = start_addr((uint8_t)(addr << 1));
    if (ok) {
        TWDR = reg;
        ok = step(_BV(TWINT) | _BV(TWEN)) == TW_MT_DATA_ACK;
    }
    for (uint8_t i = 0; ok && i < len; i++) {
        TWDR = data[i];
        ok = step(_BV(TWINT) | _BV(TWEN)) == TW_MT_DATA_ACK;
    }
    stop();
    return ok;
}

uint8_t twi_read_regs(uint8_t addr, uint8_t reg, uint8_t *data, uint8_t len) {
    uint8_t ok = start_addr((uint8_t)(addr << 1));
    if (ok) {
        TWDR = reg;
        ok = step(_BV(TWINT) | _BV(TWEN)) == TW_MT_DATA_ACK;
    }
    if (ok) ok = start_addr((uint8_t)((addr << 1) | 1));
    for (uint8_t i = 0; ok && i < len; i++) {
        uint8_t last = (uint8_t)(i + 1 == len);
        uint8_t st = step(last ? (_BV(TWINT) | _BV(TWEN)) : (_BV(TWINT) | _BV(TWEN) | _BV(TWEA)));
        ok = st == (last ? TW_MR_DATA_NACK : TW_MR_DATA_ACK);
        data[i] = TWDR;
    }
    stop();
    return ok;
}
