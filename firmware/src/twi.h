/* TWI master, polled with bounded waits (a stuck bus costs at most TWI_SPIN_MAX per step). */
#ifndef HELI_TWI_H
#define HELI_TWI_H
#include <stdint.h>

void twi_init(void);
/* write len bytes to register reg of the 7-bit address; 1 = ok */
uint8_t twi_write_reg(uint8_t addr, uint8_t reg, const uint8_t *data, uint8_t len);
/* read len bytes starting at register reg (repeated start); 1 = ok */
uint8_t twi_read_regs(uint8_t addr, uint8_t reg, uint8_t *data, uint8_t len);
#endif
