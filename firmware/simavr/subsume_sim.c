// Runs a subsume firmware on simavr's emulated ATmega328P (16 MHz) with its UART on a
// pseudo-terminal, for tests/firmware/. Inputs are set from the command line, on a schedule
// of simulated time, so a run is the same every time:
//
//   subsume_sim FIRMWARE.elf [-x SPEED] [-a CH=MV]... [-s PIN=LEVEL[@MS]]... [-e PIN=HZ]...
//                            [-w NAME=PIN]... [-t NAME=TIMER]...
//
//   -x SPEED        at most SPEED times real time while the firmware sleeps (default 1;
//                   0: as fast as the host allows)
//   -a CH=MV        millivolts on ADC channel CH (A0 = 0), from the start
//   -s PIN=LEVEL@MS drive input PIN (PD3: port D, bit 3) to LEVEL (0 or 1) at simulated MS
//                   (from the start without @MS)
//   -e PIN=HZ       a square wave of HZ on PIN from the start (an encoder)
//   -w NAME=PIN     print each change of output PIN, as NAME
//   -t NAME=TIMER   print each PWM compare value of TIMER output (0A = OC0A, 1B = OC1B), as NAME
//
// Prints "PTY /dev/pts/N" once the UART is reachable, then "OUT <simulated ms> NAME VALUE"
// per watched output change, and runs until killed. The simulated clock is the firmware's:
// every time a test checks is simulated time.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_timer.h>
#include <simavr/parts/uart_pty.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>

#define F_CPU 16000000UL
#define CYCLES_PER_MS (F_CPU / 1000)
#define MAX_ITEMS 64

static avr_t *avr;
static uart_pty_t uart;
static double speed = 1.0;
static struct timespec started;

struct level_change {
  char port;
  int bit;
  int level;
};
struct square_wave {
  char port;
  int bit;
  avr_cycle_count_t half_period;
  int level;
};
// The level each port's driven inputs are held at (see drive()).
static avr_ioport_external_t external['D' - 'B' + 1];
static struct level_change changes[MAX_ITEMS];
static struct square_wave waves[MAX_ITEMS];
static char names[MAX_ITEMS][32];
static int n_changes, n_waves, n_names;

static void usage(const char *argv0) {
  fprintf(stderr,
          "usage: %s FIRMWARE.elf [-x SPEED] [-a CH=MV]... [-s PIN=LEVEL[@MS]]... [-e PIN=HZ]..."
          " [-w NAME=PIN]... [-t NAME=TIMER]...\n",
          argv0);
  exit(2);
}

static void parse_pin(const char *pin, char *port, int *bit, const char *argv0) {
  // PD3: port D, bit 3 (the AVR's names, not the board's).
  if (strlen(pin) != 3 || pin[0] != 'P' || pin[1] < 'B' || pin[1] > 'D' || pin[2] < '0' ||
      pin[2] > '7') {
    fprintf(stderr, "%s: '%s' is not an ATmega328P pin (PB0..PD7)\n", argv0, pin);
    exit(2);
  }
  *port = pin[1];
  *bit = pin[2] - '0';
}

static avr_irq_t *pin_irq(const char *pin, const char *argv0) {
  char port;
  int bit;
  parse_pin(pin, &port, &bit, argv0);
  return avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit);
}

// Drives an input pin from outside. simavr re-raises an input pin whose PORT bit is set (the
// internal pull-up) on every write to its PORT register, which would undo a level raised
// only through the pin's IRQ (a LOW switch would read released again after the next
// digitalWrite on the same port); the port's "external" state is consulted first, so the
// level is kept there too.
static void drive(char port, int bit, int level) {
  avr_ioport_external_t *e = &external[port - 'B'];
  e->name = port;
  e->mask |= 1u << bit;
  e->value = (e->value & ~(1u << bit)) | ((level ? 1u : 0u) << bit);
  avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(port), e);
  avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit), level ? 1 : 0);
}

static const char *name_of(const char *arg, char *pin_out, size_t pin_size, const char *argv0) {
  const char *eq = strchr(arg, '=');
  if (!eq || eq == arg || n_names >= MAX_ITEMS) usage(argv0);
  size_t n = (size_t)(eq - arg) < sizeof names[0] - 1 ? (size_t)(eq - arg) : sizeof names[0] - 1;
  memcpy(names[n_names], arg, n);
  names[n_names][n] = 0;
  snprintf(pin_out, pin_size, "%s", eq + 1);
  return names[n_names++];
}

static avr_cycle_count_t apply_change(avr_t *a, avr_cycle_count_t when, void *param) {
  (void)a;
  (void)when;
  struct level_change *c = param;
  drive(c->port, c->bit, c->level);
  return 0;
}

static avr_cycle_count_t toggle(avr_t *a, avr_cycle_count_t when, void *param) {
  (void)a;
  struct square_wave *w = param;
  w->level = !w->level;
  drive(w->port, w->bit, w->level);
  return when + w->half_period;
}

static void on_output(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  printf("OUT %lu %s %u\n", (unsigned long)(avr->cycle / CYCLES_PER_MS), (const char *)param,
         (unsigned)value);
  fflush(stdout);
}

// simavr's own sleep callback sleeps the host for as long as the firmware sleeps: real time.
// This one lets the simulated clock run up to SPEED times ahead of the wall clock.
static void on_sleep(avr_t *a, avr_cycle_count_t how_long) {
  if (speed <= 0) return;
  struct timespec now;
  clock_gettime(CLOCK_MONOTONIC, &now);
  double wall_s = (now.tv_sec - started.tv_sec) + (now.tv_nsec - started.tv_nsec) / 1e9;
  double sim_s = (double)(a->cycle + how_long) / F_CPU;
  double ahead_s = sim_s / speed - wall_s;
  if (ahead_s > 0.0005) usleep((useconds_t)(ahead_s * 1e6));
}

int main(int argc, char **argv) {
  if (argc < 2) usage(argv[0]);
  static elf_firmware_t firmware;
  if (elf_read_firmware(argv[1], &firmware) != 0) {
    fprintf(stderr, "%s: cannot read %s\n", argv[0], argv[1]);
    return 1;
  }
  avr = avr_make_mcu_by_name("atmega328p");
  if (!avr) {
    fprintf(stderr, "%s: simavr has no atmega328p\n", argv[0]);
    return 1;
  }
  avr_init(avr);
  firmware.frequency = F_CPU;
  avr_load_firmware(avr, &firmware);
  avr->frequency = F_CPU;
  avr->vcc = avr->avcc = avr->aref = 5000;  // analogRead's DEFAULT reference is AVcc = 5 V
  avr->log = LOG_WARNING;
  avr->sleep = on_sleep;

  int opt;
  char pin[32];
  while ((opt = getopt(argc - 1, argv + 1, "x:a:s:e:w:t:")) != -1) {
    switch (opt) {
      case 'x':
        speed = atof(optarg);
        break;
      case 'a': {
        unsigned ch, mv;
        if (sscanf(optarg, "%u=%u", &ch, &mv) != 2 || ch > 7) usage(argv[0]);
        avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + ch), mv);
        break;
      }
      case 's': {
        int level;
        unsigned long ms = 0;
        if (n_changes >= MAX_ITEMS) usage(argv[0]);
        if (sscanf(optarg, "%3s=%d@%lu", pin, &level, &ms) < 2) usage(argv[0]);
        struct level_change *c = &changes[n_changes++];
        parse_pin(pin, &c->port, &c->bit, argv[0]);
        c->level = level != 0;
        if (ms == 0) {
          drive(c->port, c->bit, c->level);
        } else {
          avr_cycle_timer_register(avr, ms * CYCLES_PER_MS, apply_change, c);
        }
        break;
      }
      case 'e': {
        unsigned long hz;
        if (n_waves >= MAX_ITEMS) usage(argv[0]);
        if (sscanf(optarg, "%3s=%lu", pin, &hz) != 2 || hz == 0) usage(argv[0]);
        struct square_wave *w = &waves[n_waves++];
        parse_pin(pin, &w->port, &w->bit, argv[0]);
        drive(w->port, w->bit, 0);
        w->half_period = F_CPU / (2 * hz);
        avr_cycle_timer_register(avr, w->half_period, toggle, w);
        break;
      }
      case 'w': {
        const char *name = name_of(optarg, pin, sizeof pin, argv[0]);
        avr_irq_register_notify(pin_irq(pin, argv[0]), on_output, (void *)name);
        break;
      }
      case 't': {
        const char *name = name_of(optarg, pin, sizeof pin, argv[0]);
        if (strlen(pin) != 2 || pin[0] < '0' || pin[0] > '2' || (pin[1] != 'A' && pin[1] != 'B'))
          usage(argv[0]);
        int out = pin[1] == 'A' ? TIMER_IRQ_OUT_PWM0 : TIMER_IRQ_OUT_PWM1;
        avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TIMER_GETIRQ(pin[0]), out),
                                on_output, (void *)name);
        break;
      }
      default:
        usage(argv[0]);
    }
  }

  uart_pty_init(avr, &uart);
  uart_pty_connect(&uart, '0');
  printf("PTY %s\n", uart.pty.slavename);
  fflush(stdout);
  clock_gettime(CLOCK_MONOTONIC, &started);

  // Runs until the firmware crashes or the process is killed (SIGTERM's default action: a
  // graceful uart_pty_stop can block on a pty nobody reads any more).
  int state = cpu_Running;
  while (state != cpu_Done && state != cpu_Crashed) state = avr_run(avr);
  return state == cpu_Crashed ? 1 : 0;
}
