#!/bin/sh
# Installs Debian's AVR toolchain and simavr for the firmware tests (tests/firmware/): they
# build each robot's generated firmware with arduino-mk and run it on simavr's ATmega328P.
#
# Where they cannot be installed here (not root, no apt-get), this prints one line saying
# what to install and exits 0: the firmware tests then skip.
set -u

PACKAGES="gcc-avr avr-libc arduino-core-avr arduino-mk simavr libsimavr-dev libsimavrparts1 gcc make"

have_tools() {
    command -v avr-gcc >/dev/null 2>&1 \
        && [ -f /usr/share/arduino/Arduino.mk ] \
        && [ -d /usr/share/arduino/hardware/arduino/avr/cores/arduino ] \
        && [ -f /usr/include/simavr/sim_avr.h ] \
        && command -v cc >/dev/null 2>&1 \
        && command -v make >/dev/null 2>&1
}

if have_tools; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "install-firmware-tools: the AVR toolchain or simavr is missing; install Debian's packages (sudo apt-get install $PACKAGES) to run the firmware tests, which skip until then"
    exit 0
fi

export DEBIAN_FRONTEND=noninteractive
install() {
    # shellcheck disable=SC2086 # PACKAGES is a word list on purpose
    apt-get install -y -q --no-install-recommends $PACKAGES >/dev/null
}
echo "install-firmware-tools: installing Debian's AVR toolchain and simavr with apt-get"
if ! install; then
    # A fresh system has no package lists yet.
    apt-get update -q >/dev/null && install
fi
if have_tools; then
    exit 0
fi
echo "install-firmware-tools: apt-get could not install them; the firmware tests will skip"
exit 0
