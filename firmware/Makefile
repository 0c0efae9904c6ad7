# The generated firmware of the project's robots. `make -C firmware` builds robot4's and the
# wall follower's (sketch folders written by `subsume firmware`, committed so that building
# and flashing need no Python), copies their hex files here and prints their sizes, installing
# Debian's AVR toolchain first (install-toolchain.sh) when it is missing.
# `make -C firmware generate` writes the folders again from the robot files (after a change
# to a robot file or to subsume/hardware/sketch/firmware.ino; tests/firmware checks they agree).
ARDUINO_DIR := /usr/share/arduino
ROBOTS := robot4 wallfollower
SUBSUME ?= $(if $(wildcard ../.venv/bin/subsume),$(abspath ../.venv/bin/subsume),subsume)
TOOLCHAIN_OK := $(shell command -v avr-gcc >/dev/null 2>&1 \
	&& test -f $(ARDUINO_DIR)/Arduino.mk \
	&& test -d $(ARDUINO_DIR)/hardware/arduino/avr/cores/arduino && echo yes)

.PHONY: all $(ROBOTS) toolchain simavr generate clean

all: $(ROBOTS)

$(ROBOTS): toolchain
	$(MAKE) -C $@
	cp $@/build-uno/$@.hex $@.hex
	avr-size --mcu=atmega328p -C $@/build-uno/$@.elf

toolchain:
ifneq ($(TOOLCHAIN_OK),yes)
	./install-toolchain.sh
endif

generate:
	cd .. && for r in $(ROBOTS); do $(SUBSUME) firmware robots/$$r.yaml -o firmware/$$r || exit 1; done

# The simulator harness used by tests/firmware/.
simavr:
	$(MAKE) -C simavr

clean:
	for r in $(ROBOTS); do $(MAKE) -C $$r clean; done
	-$(MAKE) -C simavr clean
	rm -f $(addsuffix .hex,$(ROBOTS))
