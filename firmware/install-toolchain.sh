#!/bin/sh
# Installs Debian's AVR toolchain for building the firmware; with --simavr also the simulator
# used by tests/firmware/. Needs root (apt-get); otherwise says what to install and fails.
set -eu
PACKAGES="gcc-avr avr-libc arduino-core-avr arduino-mk"
if [ "${1:-}" = "--simavr" ]; then
    PACKAGES="$PACKAGES simavr libsimavr-dev libsimavrparts1"
fi
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "firmware toolchain missing: as root run 'apt-get install -y $PACKAGES'" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
# shellcheck disable=SC2086 # PACKAGES is a word list on purpose
if ! apt-get install -y $PACKAGES; then
    apt-get update
    apt-get install -y $PACKAGES
fi
