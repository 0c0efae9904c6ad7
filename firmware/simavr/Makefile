# simavr harness for the robot4 firmware (tests/firmware/test_firmware_simavr.py).
# Needs Debian's simavr libsimavr-dev libsimavrparts1 (firmware/install-toolchain.sh --simavr).
CC ?= cc
CFLAGS ?= -O2 -Wall -Wextra
CPPFLAGS += -I/usr/include/simavr  # uart_pty.h includes "sim_irq.h" unqualified
LDLIBS = -lsimavr -lsimavrparts -lpthread -lutil

.PHONY: all clean
all: robot4_sim

robot4_sim: robot4_sim.c
	$(CC) $(CPPFLAGS) $(CFLAGS) -o $@ $< $(LDLIBS)

clean:
	rm -f robot4_sim
