# Reference firmware. `make -C firmware` builds robot4 and copies its hex to firmware/robot4.hex,
# installing Debian's AVR toolchain first (install-toolchain.sh) when it is missing.
ARDUINO_DIR := /usr/share/arduino
TOOLCHAIN_OK := $(shell command -v avr-gcc >/dev/null 2>&1 \
	&& test -f $(ARDUINO_DIR)/Arduino.mk \
	&& test -d $(ARDUINO_DIR)/hardware/arduino/avr/cores/arduino && echo yes)

.PHONY: all robot4 toolchain simavr clean

all: robot4

robot4: toolchain
	$(MAKE) -C robot4
	cp robot4/build-uno/robot4.hex robot4.hex
	avr-size --mcu=atmega328p -C robot4/build-uno/robot4.elf

toolchain:
ifneq ($(TOOLCHAIN_OK),yes)
	./install-toolchain.sh
endif

# The simulator harness used by tests/firmware/test_firmware_simavr.py.
simavr: robot4
	$(MAKE) -C simavr

clean:
	$(MAKE) -C robot4 clean
	-$(MAKE) -C simavr clean
	rm -f robot4.hex
