#include "sensors.h"

#include "pins.h"
#include "twi.h"

/* registers (DESIGN.md erratum 14, datasheets; same sequence as heli_interface.i2c) */
#define ADXL345_DEVID 0x00
#define ADXL345_BW_RATE 0x2C
#define ADXL345_POWER_CTL 0x2D
#define ADXL345_DATA_FORMAT 0x31
#define ADXL345_DATAX0 0x32 /* LSB first */
#define ITG3200_WHO_AM_I 0x00
#define ITG3200_SMPLRT_DIV 0x15
#define ITG3200_DLPF_FS 0x16
#define ITG3200_XOUT_H 0x1D /* MSB first */
#define ITG3200_PWR_MGM 0x3E
#define HMC5843_CRA 0x00
#define HMC5843_CRB 0x01
#define HMC5843_MODE 0x02
#define HMC5843_XOUT_H 0x03 /* MSB first */
#define HMC5843_ID_A 0x0A

static uint8_t wr(uint8_t addr, uint8_t reg, uint8_t v) { return twi_write_reg(addr, reg, &v, 1); }

uint8_t sensors_init(void) {
    uint8_t ok = 0, b[3];
    if (twi_read_regs(ADXL345_ADDR, ADXL345_DEVID, b, 1) && b[0] == 0xE5 &&
        wr(ADXL345_ADDR, ADXL345_DATA_FORMAT, 0x00) &&   /* +-2 g, 256 LSB/g */
        wr(ADXL345_ADDR, ADXL345_BW_RATE, 0x0A) &&       /* 100 Hz ODR */
        wr(ADXL345_ADDR, ADXL345_POWER_CTL, 0x08))       /* bit 3: measure */
        ok |= SEN_ADXL;
    if (twi_read_regs(ITG3200_ADDR, ITG3200_WHO_AM_I, b, 1) && (b[0] & 0x7E) == 0x68 &&
        wr(ITG3200_ADDR, ITG3200_PWR_MGM, 0x01) &&       /* PLL on X gyro */
        wr(ITG3200_ADDR, ITG3200_SMPLRT_DIV, 0x00) &&    /* 1 kHz */
        wr(ITG3200_ADDR, ITG3200_DLPF_FS, 0x1B))         /* FS_SEL 3, DLPF 42 Hz */
        ok |= SEN_ITG;
    if (twi_read_regs(HMC5843_ADDR, HMC5843_ID_A, b, 3) && b[0] == 'H' && b[1] == '4' && b[2] == '3' &&
        wr(HMC5843_ADDR, HMC5843_CRA, 0x18) &&           /* 50 Hz output */
        wr(HMC5843_ADDR, HMC5843_CRB, 0x20) &&           /* gain 1, 1300 LSB/Ga */
        wr(HMC5843_ADDR, HMC5843_MODE, 0x00))            /* continuous */
        ok |= SEN_HMC;
    return ok;
}

uint8_t sensors_read(int16_t raw[9]) {
    uint8_t ok = 0, b[6];
    if (twi_read_regs(ADXL345_ADDR, ADXL345_DATAX0, b, 6)) {
        for (uint8_t i = 0; i < 3; i++) raw[i] = (int16_t)(b[2 * i] | ((uint16_t)b[2 * i + 1] << 8));
        ok |= SEN_ADXL;
    }
    if (twi_read_regs(ITG3200_ADDR, ITG3200_XOUT_H, b, 6)) {
        for (uint8_t i = 0; i < 3; i++) raw[3 + i] = (int16_t)(((uint16_t)b[2 * i] << 8) | b[2 * i + 1]);
        ok |= SEN_ITG;
    }
    if (twi_read_regs(HMC5843_ADDR, HMC5843_XOUT_H, b, 6)) {
        for (uint8_t i = 0; i < 3; i++) raw[6 + i] = (int16_t)(((uint16_t)b[2 * i] << 8) | b[2 * i + 1]);
        ok |= SEN_HMC;
    }
    return ok;
}
