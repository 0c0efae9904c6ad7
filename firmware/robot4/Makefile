# robot4 firmware for an Arduino Uno, built with Debian's arduino-mk (see firmware/README.md).
#   make            build build-uno/robot4.hex and .elf
#   make upload     flash it (MONITOR_PORT=/dev/ttyACM0 by default)
TARGET       = robot4
BOARD_TAG    = uno
ARDUINO_DIR  = /usr/share/arduino
ARDUINO_LIBS =
MONITOR_PORT ?= /dev/ttyACM0

# Debian's avr-gcc 5.4 float.h defines DECIMAL_DIG for C99 only; the core's WString.cpp needs it.
CXXFLAGS_STD = -std=gnu++11
CPPFLAGS    += -DDECIMAL_DIG=__DECIMAL_DIG__

ifeq ($(wildcard $(ARDUINO_DIR)/Arduino.mk),)
$(error arduino-mk is missing: run firmware/install-toolchain.sh or apt-get install gcc-avr avr-libc arduino-core-avr arduino-mk)
endif
include $(ARDUINO_DIR)/Arduino.mk
