/* SEN-10724 on TWI: ADXL345, ITG-3200, HMC5843 (DESIGN.md erratum 14). */
#ifndef HELI_SENSORS_H
#define HELI_SENSORS_H
#include <stdint.h>

#define SEN_ADXL 1
#define SEN_ITG 2
#define SEN_HMC 4

/* identity checks + configuration; returns the mask of the chips that answered */
uint8_t sensors_init(void);
/* one sample into raw (ax ay az gx gy gz mx my mz, board axes = chip register order);
 * a chip that fails keeps its previous values; returns the mask of chips read */
uint8_t sensors_read(int16_t raw[9]);
#endif
