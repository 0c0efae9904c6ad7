// Runs the robot4 firmware on simavr's emulated ATmega328P (16 MHz) with its UART on a
// pseudo-terminal, constant voltages on A0..A5 and an optional square wave on the encoder pin.
//
//   robot4_sim FIRMWARE.elf [ENCODER_HZ [MV_A0 MV_A1 MV_A2 MV_A3 MV_A4 MV_A5]]
//
// Prints "PTY /dev/pts/N" once the UART is reachable, then one line per motor output change,
// "MOTOR <simulated ms> <pin> <value>" (pin IN1..IN4 with 0/1, or PWM_L/PWM_R with the
// timer's compare value), and runs until killed. Used by tests/firmware/test_firmware_simavr.py;
// the simulated clock runs as fast as the host allows.
#include <stdio.h>
#include <stdlib.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_timer.h>
#include <simavr/parts/uart_pty.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>

#define F_CPU 16000000UL
#define ADC_CHANNELS 6

static avr_t *avr;
static uart_pty_t uart;
static avr_irq_t *encoder_pin;
static avr_cycle_count_t encoder_half_period;
static int encoder_level;
static avr_cycle_count_t toggle_encoder(avr_t *a, avr_cycle_count_t when, void *param) {
  (void)a;
  (void)param;
  encoder_level = !encoder_level;
  avr_raise_irq(encoder_pin, encoder_level);
  return when + encoder_half_period;
}

static void on_motor_output(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  unsigned long ms = (unsigned long)(avr->cycle / (F_CPU / 1000));
  printf("MOTOR %lu %s %u\n", ms, (const char *)param, (unsigned)value);
  fflush(stdout);
}

static void watch(avr_irq_t *irq, const char *name) {
  avr_irq_register_notify(irq, on_motor_output, (void *)name);
}

int main(int argc, char **argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: %s FIRMWARE.elf [ENCODER_HZ [MV_A0 .. MV_A5]]\n", argv[0]);
    return 2;
  }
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

  for (int ch = 0; ch < ADC_CHANNELS; ch++) {
    uint32_t mv = argc > 3 + ch ? (uint32_t)strtoul(argv[3 + ch], NULL, 10) : 1000u * (ch + 1) / 2;
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + ch), mv);
  }

  // D4 high: the encoder's direction input says "forward".
  avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 4), 1);
  encoder_pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2);
  unsigned long encoder_hz = argc > 2 ? strtoul(argv[2], NULL, 10) : 0;
  if (encoder_hz > 0) {
    encoder_half_period = F_CPU / (2 * encoder_hz);
    avr_cycle_timer_register(avr, encoder_half_period, toggle_encoder, NULL);
  }

  // The pin map of firmware/README.md: IN1 = D7 = PD7, IN2 = D8 = PB0, IN3 = D9 = PB1,
  // IN4 = D10 = PB2, ENA = D5 = OC0B, ENB = D6 = OC0A.
  watch(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 7), "IN1");
  watch(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 0), "IN2");
  watch(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 1), "IN3");
  watch(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 2), "IN4");
  watch(avr_io_getirq(avr, AVR_IOCTL_TIMER_GETIRQ('0'), TIMER_IRQ_OUT_PWM1), "PWM_L");
  watch(avr_io_getirq(avr, AVR_IOCTL_TIMER_GETIRQ('0'), TIMER_IRQ_OUT_PWM0), "PWM_R");

  uart_pty_init(avr, &uart);
  uart_pty_connect(&uart, '0');
  printf("PTY %s\n", uart.pty.slavename);
  fflush(stdout);

  // Runs until the firmware crashes or the process is killed (SIGTERM's default action: a
  // graceful uart_pty_stop can block on a pty nobody reads any more).
  int state = cpu_Running;
  while (state != cpu_Done && state != cpu_Crashed) state = avr_run(avr);
  return state == cpu_Crashed ? 1 : 0;
}
