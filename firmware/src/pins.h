/* Pin map of the heli rig firmware (Arduino Mega 2560, ATmega2560).
 *
 * The one place of the pin facts: the firmware and the simavr harness shim include this
 * header (plain macros only, no avr-libc, so it compiles for the host too).
 *
 * PWM channels in the host's DEFAULT_WIRE_ORDER (heli_interface.actuators), 50 Hz
 * hardware PWM from the 16-bit timers 3 and 4 (fast PWM, TOP = ICRn, prescaler 8):
 *   ch  output               Arduino pin  AVR pin  compare unit  (annex I pin)
 *   0   esc                  D3           PE5      OC3C          MotorDC 3
 *   1   collective_servo     D5           PE3      OC3A          SERVO1 5
 *   2   lateral_servo        D6           PH3      OC4A          SERVO2 6
 *   3   longitudinal_servo   D7           PH4      OC4B          SERVO3 7
 *   4   tail_servo           D8           PH5      OC4C          SERVO4 8
 * Timer 3 compare B (OC3B, D2/PE4, pin not driven) is the 50 Hz tick, 2.5 ms after the
 * start of each PWM period (after every pulse has ended).
 *
 * UART0 (D0 RX / D1 TX, the Mega's USB serial): 115200 8N1.
 * TWI: SDA D20 (PD1), SCL D21 (PD0); SEN-10724: ADXL345 0x53, ITG-3200 0x68, HMC5843 0x1E.
 * ADC: A0 (PF0) pitch pot, A1 (PF1) roll pot, A2 (PF2) yaw pot; AVcc (5 V) reference.
 */
#ifndef HELI_PINS_H
#define HELI_PINS_H

#define PWM_N_CHANNELS 5

/* port letter, bit, Arduino pin of each channel (index = wire order) */
#define PWM_CH0_PORT 'E'
#define PWM_CH0_BIT 5
#define PWM_CH0_ARDUINO 3
#define PWM_CH1_PORT 'E'
#define PWM_CH1_BIT 3
#define PWM_CH1_ARDUINO 5
#define PWM_CH2_PORT 'H'
#define PWM_CH2_BIT 3
#define PWM_CH2_ARDUINO 6
#define PWM_CH3_PORT 'H'
#define PWM_CH3_BIT 4
#define PWM_CH3_ARDUINO 7
#define PWM_CH4_PORT 'H'
#define PWM_CH4_BIT 5
#define PWM_CH4_ARDUINO 8

#define PWM_PORTS {PWM_CH0_PORT, PWM_CH1_PORT, PWM_CH2_PORT, PWM_CH3_PORT, PWM_CH4_PORT}
#define PWM_BITS {PWM_CH0_BIT, PWM_CH1_BIT, PWM_CH2_BIT, PWM_CH3_BIT, PWM_CH4_BIT}
#define PWM_ARDUINO_PINS {PWM_CH0_ARDUINO, PWM_CH1_ARDUINO, PWM_CH2_ARDUINO, PWM_CH3_ARDUINO, PWM_CH4_ARDUINO}

/* ADC channels of the joint potentiometers: A0 pitch, A1 roll, A2 yaw */
#define ADC_N_JOINTS 3

/* TWI addresses (7-bit) of the SEN-10724 chips (DESIGN.md erratum 14) */
#define ADXL345_ADDR 0x53
#define ITG3200_ADDR 0x68
#define HMC5843_ADDR 0x1E

#endif
