# simavr harness for the generated firmware (tests/firmware/): runs an .elf on an emulated
# ATmega328P with its UART on a pseudo-terminal (see subsume_sim.c for its options).
# Needs Debian's simavr libsimavr-dev libsimavrparts1 (firmware/install-toolchain.sh --simavr).
CC ?= cc
CFLAGS ?= -O2 -Wall -Wextra
CPPFLAGS += -I/usr/include/simavr  # uart_pty.h includes "sim_irq.h" unqualified
LDLIBS = -lsimavr -lsimavrparts -lpthread -lutil

.PHONY: all clean
all: subsume_sim

subsume_sim: subsume_sim.c
	$(CC) $(CPPFLAGS) $(CFLAGS) -o $@ $< $(LDLIBS)

clean:
	rm -f subsume_sim
