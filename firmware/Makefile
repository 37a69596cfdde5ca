# Heli rig firmware (ATmega2560 @ 16 MHz, avr-gcc + avr-libc) and its simavr harness shim.
#   make -C firmware          -> build/heli_rig.elf, build/heli_rig.hex, build/libheli_simavr.so
#   make -C firmware debug    -> build/heli_rig_debug.elf (understands #HANG: spins, WDT resets)
#   make -C firmware size     -> flash / RAM use (avr-size)
MCU = atmega2560
F_CPU = 16000000UL
CC = avr-gcc
OBJCOPY = avr-objcopy
SIZE = avr-size
HOSTCC ?= cc
CFLAGS = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -Wall -Wextra -Werror -ffunction-sections -fdata-sections
LDFLAGS = -mmcu=$(MCU) -Wl,--gc-sections
SRC = $(wildcard src/*.c)
HDR = $(wildcard src/*.h)
B = build

all: $(B)/heli_rig.elf $(B)/heli_rig.hex $(B)/libheli_simavr.so

debug: $(B)/heli_rig_debug.elf

$(B):
	mkdir -p $(B)

$(B)/heli_rig.elf: $(SRC) $(HDR) Makefile | $(B)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ $(SRC)

$(B)/heli_rig_debug.elf: $(SRC) $(HDR) Makefile | $(B)
	$(CC) $(CFLAGS) -DHELI_DEBUG_HANG $(LDFLAGS) -o $@ $(SRC)

$(B)/heli_rig.hex: $(B)/heli_rig.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

$(B)/libheli_simavr.so: $(wildcard harness/*.c) $(wildcard harness/*.h) src/pins.h Makefile | $(B)
	$(HOSTCC) -O2 -g -fPIC -shared -Wall -Wextra -Werror -I/usr/include/simavr -Isrc -o $@ $(wildcard harness/*.c) -lsimavr

size: $(B)/heli_rig.elf
	$(SIZE) $<

clean:
	rm -rf $(B)

.PHONY: all debug size clean
