// A small C face over libsimavr for subsume's firmware backend (subsume/backends/firmware/avr.py
// loads it with ctypes). One emulated AVR per handle, run only when asked and only as far as
// asked: no threads, no pty, no wall clock. Bytes the firmware writes to its UART are kept until
// the host pulls them; bytes the host pushes are fed to the UART as its receive FIFO allows.
//
// Built on first use (or by `make -C firmware simavr`):
//   cc -shared -fPIC -O2 -I/usr/include/simavr avr.c -o libsubsume_avr.so -lsimavr
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_timer.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>

#define RX_CAP 4096  // host -> firmware bytes waiting for the UART's FIFO
#define TX_CAP 8192  // firmware -> host bytes waiting to be pulled
#define MAX_TRAINS 8

// A train of pin toggles, one every half_period cycles: what a wheel encoder sends.
typedef struct {
  avr_irq_t *irq;
  int level;
  uint32_t left;
  avr_cycle_count_t half_period;
  struct subsume_avr *owner;
} train_t;

typedef struct subsume_avr {
  avr_t *avr;
  elf_firmware_t firmware;
  avr_irq_t *uart_in;
  int xoff;
  uint8_t rx[RX_CAP];
  uint32_t rx_head, rx_len;
  uint8_t tx[TX_CAP];
  uint32_t tx_len;
  uint32_t tx_dropped;
  train_t trains[MAX_TRAINS];
  int ntrains;
} subsume_avr_t;

// simavr's own sleep callback usleeps to keep pace with the wall clock; in the loop the
// simulator owns time, so an AVR in sleep_mode() skips straight to its next timer.
static void no_sleep(avr_t *avr, avr_cycle_count_t how_long) {
  (void)avr;
  (void)how_long;
}

// simavr logs every firmware load ("Loaded 4362 .text") on stdout; only its errors matter here.
static void quiet_logger(avr_t *avr, const int level, const char *format, va_list ap) {
  (void)avr;
  if (level <= LOG_ERROR) vfprintf(stderr, format, ap);
}

static void feed(subsume_avr_t *s) {
  while (!s->xoff && s->rx_len > 0) {
    uint8_t b = s->rx[s->rx_head];
    s->rx_head = (s->rx_head + 1) % RX_CAP;
    s->rx_len--;
    avr_raise_irq(s->uart_in, b);  // may raise XOFF (reentrantly) when the FIFO fills
  }
}

static void on_uart_out(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  subsume_avr_t *s = param;
  if (s->tx_len < TX_CAP) {
    s->tx[s->tx_len++] = (uint8_t)value;
  } else {
    s->tx_dropped++;
  }
}

static void on_xon(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)value;
  subsume_avr_t *s = param;
  s->xoff = 0;
  feed(s);
}

static void on_xoff(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)value;
  subsume_avr_t *s = param;
  s->xoff = 1;
}

static avr_cycle_count_t toggle(avr_t *avr, avr_cycle_count_t when, void *param) {
  (void)avr;
  train_t *t = param;
  if (t->left == 0) return 0;
  t->level = !t->level;
  avr_raise_irq(t->irq, t->level);
  t->left--;
  return t->left > 0 ? when + t->half_period : 0;
}

// simavr 1.6 knows no phase-correct PWM mode (WGM 1) for the ATmega328P's timers: it takes it
// for a timer whose top is 0 and wakes the chip every timer tick (every 64 cycles under the
// Arduino core, which puts timers 1 and 2 in that mode), five times the firmware's own work.
// Filling the gap makes those timers count to 0xFF as the chip does; later simavr has it.
static void fill_pwm_modes(avr_t *avr) {
  for (avr_io_t *io = avr->io_port; io; io = io->next) {
    if (strcmp(io->kind, "timer") != 0) continue;
    avr_timer_t *t = (avr_timer_t *)io;
    avr_timer_wgm_t pc8 = AVR_TIMER_WGM_FCPWM8();
    if (t->wgm_op[1].kind == avr_timer_wgm_none) t->wgm_op[1] = pc8;
    if (t->name == '1') {
      avr_timer_wgm_t pc9 = AVR_TIMER_WGM_FCPWM9(), pc10 = AVR_TIMER_WGM_FCPWM10();
      if (t->wgm_op[2].kind == avr_timer_wgm_none) t->wgm_op[2] = pc9;
      if (t->wgm_op[3].kind == avr_timer_wgm_none) t->wgm_op[3] = pc10;
    }
  }
}

static avr_irq_t *pin_irq(subsume_avr_t *s, char port, int bit) {
  return avr_io_getirq(s->avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit);
}

// Returns a handle, or NULL with a sentence in err.
subsume_avr_t *subsume_avr_new(const char *elf, const char *mcu, uint32_t frequency,
                               uint32_t vcc_mv, char *err, int errlen) {
  avr_global_logger_set(quiet_logger);
  subsume_avr_t *s = calloc(1, sizeof *s);
  if (!s) {
    snprintf(err, errlen, "out of memory");
    return NULL;
  }
  if (elf_read_firmware(elf, &s->firmware) != 0) {
    snprintf(err, errlen, "cannot read firmware %s", elf);
    free(s);
    return NULL;
  }
  s->avr = avr_make_mcu_by_name(mcu);
  if (!s->avr) {
    snprintf(err, errlen, "simavr has no MCU named %s", mcu);
    free(s);
    return NULL;
  }
  avr_init(s->avr);
  fill_pwm_modes(s->avr);
  s->avr->sleep = no_sleep;
  s->avr->log = LOG_ERROR;
  s->firmware.frequency = frequency;
  avr_load_firmware(s->avr, &s->firmware);
  free(s->firmware.flash);  // copied into the chip's flash: a run keeps no second copy
  s->firmware.flash = NULL;
  s->avr->frequency = frequency;
  s->avr->vcc = s->avr->avcc = s->avr->aref = vcc_mv;

  // The UART's bytes go to the host, not to simavr's stdout log (AVR_UART_FLAG_STDIO), and a
  // firmware polling its status register must not usleep on the wall clock
  // (AVR_UART_FLAG_POOL_SLEEP: it did for about 60% of a run's time).
  uint32_t flags = 0;
  avr_ioctl(s->avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  s->uart_in = avr_io_getirq(s->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_register_notify(avr_io_getirq(s->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                          on_uart_out, s);
  avr_irq_register_notify(avr_io_getirq(s->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                          on_xon, s);
  avr_irq_register_notify(avr_io_getirq(s->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                          on_xoff, s);
  return s;
}

void subsume_avr_free(subsume_avr_t *s) {
  if (!s) return;
  for (int i = 0; i < s->ntrains; i++) avr_cycle_timer_cancel(s->avr, toggle, &s->trains[i]);
  avr_terminate(s->avr);
  free(s->avr);
  free(s);
}

// Runs until the cycle count reaches `cycle` (a sleeping AVR may pass it by up to its next
// timer). Returns simavr's state: cpu_Done or cpu_Crashed mean it stopped for good.
int subsume_avr_run_until(subsume_avr_t *s, uint64_t cycle) {
  int state = s->avr->state;
  feed(s);
  while (s->avr->cycle < cycle) {
    state = avr_run(s->avr);
    if (state == cpu_Done || state == cpu_Crashed) break;
  }
  return state;
}

uint64_t subsume_avr_cycle(subsume_avr_t *s) { return s->avr->cycle; }

// Millivolts on ADC input `channel` (simavr turns them into counts against AVcc at conversion).
void subsume_avr_set_adc_mv(subsume_avr_t *s, int channel, uint32_t mv) {
  avr_raise_irq(avr_io_getirq(s->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + channel), mv);
}

// Drives an input pin from outside (a switch, an encoder's direction channel).
void subsume_avr_set_pin(subsume_avr_t *s, char port, int bit, int level) {
  avr_raise_irq(pin_irq(s, port, bit), level ? 1 : 0);
}

// Adds `toggles` level changes to the pin's train, one every `half_period` cycles from now
// (or after the ones still pending). Returns -1 when every train is taken.
int subsume_avr_pulse(subsume_avr_t *s, char port, int bit, uint32_t toggles,
                      uint64_t half_period) {
  avr_irq_t *irq = pin_irq(s, port, bit);
  train_t *t = NULL;
  for (int i = 0; i < s->ntrains; i++)
    if (s->trains[i].irq == irq) t = &s->trains[i];
  if (!t) {
    if (s->ntrains == MAX_TRAINS) return -1;
    t = &s->trains[s->ntrains++];
    t->irq = irq;
    t->level = 0;
    t->owner = s;
  }
  if (toggles == 0) return 0;
  t->half_period = half_period > 0 ? half_period : 1;
  int idle = t->left == 0;
  t->left += toggles;
  if (idle) avr_cycle_timer_register(s->avr, t->half_period, toggle, t);
  return 0;
}

// A byte of the data space (I/O registers included): port, direction, timer registers.
uint8_t subsume_avr_peek(subsume_avr_t *s, uint16_t addr) { return s->avr->data[addr]; }

// Queues host bytes for the UART; returns how many were taken (the rest did not fit).
int subsume_avr_uart_push(subsume_avr_t *s, const uint8_t *data, int n) {
  int taken = 0;
  while (taken < n && s->rx_len < RX_CAP) {
    s->rx[(s->rx_head + s->rx_len) % RX_CAP] = data[taken++];
    s->rx_len++;
  }
  feed(s);
  return taken;
}

// Moves up to `cap` bytes the firmware sent into buf; returns how many.
int subsume_avr_uart_pull(subsume_avr_t *s, uint8_t *buf, int cap) {
  int n = (int)s->tx_len < cap ? (int)s->tx_len : cap;
  memcpy(buf, s->tx, (size_t)n);
  memmove(s->tx, s->tx + n, s->tx_len - (uint32_t)n);
  s->tx_len -= (uint32_t)n;
  return n;
}

// run_until and uart_pull in one call (the host polls the UART a thousand times a simulated
// second): returns how many bytes went into buf, and the run state in *state.
int subsume_avr_advance(subsume_avr_t *s, uint64_t cycle, uint8_t *buf, int cap, int *state) {
  int st = s->avr->state;
  if (st != cpu_Done && st != cpu_Crashed) st = subsume_avr_run_until(s, cycle);
  *state = st;
  return s->tx_len ? subsume_avr_uart_pull(s, buf, cap) : 0;
}

uint32_t subsume_avr_uart_dropped(subsume_avr_t *s) { return s->tx_dropped; }
