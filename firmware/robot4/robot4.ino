// subsume's generic firmware for an ATmega328P board (Arduino Uno, Nano), serial protocol v2.
//
// One source for every robot: what differs per robot (its manifest, which pins each sensor
// element and motor driver input is wired to) is in robot_config.h, which
// `subsume firmware ROBOT -o DIR` writes from the robot file's hardware: section. Do not edit
// the copy in a generated folder; change the robot file and generate again.
//
// Wire protocol v2 (docs/serial-protocol.md) at SERIAL_BAUD 8N1:
//   frame = COBS(type:u8 | seq:u8 | body | crc:u16 LE) followed by 0x00,
//   crc   = CRC-16/CCITT-FALSE over type|seq|body.
// At boot and in answer to every HELLO request it sends its manifest (MANIFEST parts; the
// bytes were made by the host's own code, so host and device agree by construction). It
// answers CONFIG with ACK, streams SENSORS (laid out by the manifest) every report period
// (20 ms until configured), drives the motor driver from MOTOR frames, and stops the motors
// when no valid MOTOR frame arrived within the motor timeout (250 ms unless CONFIG sets
// another). Between loop iterations it sleeps in SLEEP_MODE_IDLE: timer 0 (millis) and the
// UART wake it, so nothing is missed, the board draws less, and a simulator can skip ahead.
//
// Pin conventions (docs/hardware.md):
//   analogue inputs  raw 10-bit analogRead against AVcc (5 V): volts * 1024 / 5, at most
//                    1023 (an 8-bit channel sends the top 8 bits);
//   digital inputs   INPUT_PULLUP, active low: a switch closed to ground reads 1;
//   counters         rising edges on an external-interrupt pin; while the optional direction
//                    pin (pull-up) is LOW each edge counts down; 16-bit channels wrap;
//   motors           power p (-1000..1000) -> PWM duty round(|p| * 255 / 1000); two direction
//                    pins: HIGH/LOW forward, LOW/HIGH reverse, LOW/LOW stop; one: HIGH
//                    forward, LOW reverse.

#include <Arduino.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <util/atomic.h>

// ---- what robot_config.h describes -------------------------------------------------------------
#define ATTACH_ANALOG 0
#define ATTACH_DIGITAL 1
#define ATTACH_COUNTER 2

// One sensor of the manifest, in manifest order. `width` is bytes per value on the wire (1, 2
// or 4; 0 for bits). `first` indexes SENSOR_PINS (analogue, digital) or the counters.
struct Channel {
  uint8_t attach;
  uint8_t width;
  uint8_t count;
  uint8_t first;
};

struct MotorPins {
  uint8_t pwm;
  uint8_t dir_a;
  uint8_t dir_b;  // NO_PIN: a DIR + PWM driver with one direction input
  bool reversed;
};

#define NO_PIN 0xFF

#include "robot_config.h"

// ---- protocol constants (keep in step with subsume/backends/serial/framing.py, protocol.py) ----
#define TYPE_HELLO 0x01
#define TYPE_CONFIG 0x02
#define TYPE_MOTOR 0x03
#define TYPE_ACK 0x05
#define TYPE_MANIFEST 0x06
#define TYPE_SENSORS 0x07

#define FLAG_MOTOR_TIMEOUT (1u << 0)
#define FLAG_CONFIGURED (1u << 1)
#define FLAG_MOTOR_ACTIVE (1u << 2)

#define MAX_PACKET 128  // decoded type|seq|body|crc
#define MAX_FRAME 144   // encoded bytes buffered before a delimiter
#define HEADER 2        // type, seq
#define MOTOR_SCALE 1000

#define DEFAULT_REPORT_PERIOD_MS 20
#define MIN_REPORT_PERIOD_MS 5

#if 5 + READINGS_SIZE + HEADER + 2 > MAX_PACKET
#error "the robot's readings do not fit one SENSORS frame"
#endif
#if COUNTER_COUNT > 2
#error "an ATmega328P has two external interrupts (INT0 on D2, INT1 on D3)"
#endif

// ---- state ----------------------------------------------------------------------------------------
static uint16_t report_period_ms = DEFAULT_REPORT_PERIOD_MS;
static uint16_t motor_timeout_ms = DEFAULT_MOTOR_TIMEOUT_MS;
static bool configured = false;
static bool motor_timed_out = false;  // set when the timeout stops the motors
static bool motor_active = false;
static uint32_t last_motor_ms = 0;
static uint32_t last_report_ms = 0;
static uint8_t tx_seq = 0;

static uint8_t rx_buf[MAX_FRAME];
static uint8_t rx_len = 0;
static bool rx_overflow = false;
// Frames are built in place: the body goes straight after type and seq.
static uint8_t tx_packet[MAX_PACKET];
static uint8_t tx_frame[MAX_PACKET + MAX_PACKET / 254 + 2];

// Receive diagnostics; not on the wire, visible in a debugger or simulator.
static uint16_t rx_frames_ok = 0;
static uint16_t rx_oversize = 0;
static uint16_t rx_cobs_errors = 0;
static uint16_t rx_crc_errors = 0;
static uint16_t rx_length_errors = 0;
static uint16_t rx_unknown_types = 0;

// ---- counters (wheel encoders) ---------------------------------------------------------------------
#if COUNTER_COUNT > 0
static volatile int32_t counters[COUNTER_COUNT];
// Direction inputs are read through their port register: an ISR has no time for digitalRead.
static volatile uint8_t *counter_dir_in[COUNTER_COUNT];
static uint8_t counter_dir_mask[COUNTER_COUNT];

static inline void count_edge(uint8_t i) {
  if (counter_dir_in[i] == 0 || (*counter_dir_in[i] & counter_dir_mask[i])) {
    counters[i]++;
  } else {
    counters[i]--;
  }
}
static void counter0_isr() { count_edge(0); }
#if COUNTER_COUNT > 1
static void counter1_isr() { count_edge(1); }
#endif

static void counters_begin() {
  static const uint8_t pins[COUNTER_COUNT] = COUNTER_PINS;
  static const uint8_t dir_pins[COUNTER_COUNT] = COUNTER_DIR_PINS;
  for (uint8_t i = 0; i < COUNTER_COUNT; i++) {
    pinMode(pins[i], INPUT_PULLUP);
    if (dir_pins[i] != NO_PIN) {
      pinMode(dir_pins[i], INPUT_PULLUP);
      counter_dir_in[i] = portInputRegister(digitalPinToPort(dir_pins[i]));
      counter_dir_mask[i] = digitalPinToBitMask(dir_pins[i]);
    }
  }
  attachInterrupt(digitalPinToInterrupt(pins[0]), counter0_isr, RISING);
#if COUNTER_COUNT > 1
  attachInterrupt(digitalPinToInterrupt(pins[1]), counter1_isr, RISING);
#endif
}

static int32_t counter_value(uint8_t i) {
  int32_t value;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { value = counters[i]; }  // 4 bytes: not atomic on AVR
  return value;
}
#else
static void counters_begin() {}
static int32_t counter_value(uint8_t) { return 0; }
#endif

// ---- CRC-16/CCITT-FALSE and COBS ---------------------------------------------------------------------
static uint16_t crc16_ccitt(const uint8_t *data, uint8_t len) {
  uint16_t crc = 0xFFFF;
  for (uint8_t i = 0; i < len; i++) {
    crc ^= (uint16_t)data[i] << 8;
    for (uint8_t bit = 0; bit < 8; bit++) {
      crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
  }
  return crc;
}

// Encodes len bytes of in into out (room for len + len / 254 + 1 bytes); returns the length.
static uint8_t cobs_encode(const uint8_t *in, uint8_t len, uint8_t *out) {
  uint8_t code_at = 0;
  uint8_t code = 1;
  uint8_t o = 1;
  for (uint8_t i = 0; i < len; i++) {
    if (in[i] == 0) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
    } else {
      out[o++] = in[i];
      code++;
      if (code == 0xFF && i + 1 < len) {
        out[code_at] = code;
        code_at = o++;
        code = 1;
      }
    }
  }
  out[code_at] = code;
  return o;
}

// Decodes len bytes (no delimiter) into out (capacity cap); returns the length, or -1 when the
// bytes are not valid COBS, or -2 when the result would not fit.
static int16_t cobs_decode(const uint8_t *in, uint8_t len, uint8_t *out, uint8_t cap) {
  uint16_t i = 0;
  uint8_t o = 0;
  if (len == 0) return -1;
  while (i < len) {
    uint8_t code = in[i];
    if (code == 0 || i + code > len) return -1;
    for (uint8_t k = 1; k < code; k++) {
      if (o >= cap) return -2;
      out[o++] = in[i + k];
    }
    i += code;
    if (code != 0xFF && i < len) {
      if (o >= cap) return -2;
      out[o++] = 0;
    }
  }
  return o;
}

// ---- sending ---------------------------------------------------------------------------------------------
static uint8_t *const tx_body = tx_packet + HEADER;

static void put_u16(uint8_t *p, uint16_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
  p[2] = (uint8_t)(v >> 16);
  p[3] = (uint8_t)(v >> 24);
}

// Sends tx_body[0 .. body_len) as a frame of `type`.
static void send_packet(uint8_t type, uint8_t body_len) {
  uint8_t n = HEADER + body_len;
  tx_packet[0] = type;
  tx_packet[1] = tx_seq++;
  put_u16(&tx_packet[n], crc16_ccitt(tx_packet, n));
  n += 2;
  uint8_t m = cobs_encode(tx_packet, n, tx_frame);
  tx_frame[m++] = 0x00;
  Serial.write(tx_frame, m);
}

static void send_manifest() {
  const uint8_t total = (MANIFEST_SIZE + MANIFEST_CHUNK - 1) / MANIFEST_CHUNK;
  for (uint8_t i = 0; i < total; i++) {
    uint16_t start = (uint16_t)i * MANIFEST_CHUNK;
    uint8_t n = MANIFEST_SIZE - start < MANIFEST_CHUNK ? MANIFEST_SIZE - start : MANIFEST_CHUNK;
    tx_body[0] = i;
    tx_body[1] = total;
    memcpy_P(&tx_body[2], &MANIFEST[start], n);
    send_packet(TYPE_MANIFEST, 2 + n);
  }
}

static void send_ack(uint8_t acked_type) {
  tx_body[0] = acked_type;
  send_packet(TYPE_ACK, 1);
}

static uint8_t flags() {
  uint8_t f = 0;
  if (motor_timed_out) f |= FLAG_MOTOR_TIMEOUT;
  if (configured) f |= FLAG_CONFIGURED;
  if (motor_active) f |= FLAG_MOTOR_ACTIVE;
  return f;
}

// Packs every channel's values in manifest order (docs/serial-protocol.md, 8.5).
static uint8_t read_sensors(uint8_t *out) {
  uint8_t n = 0;
  for (uint8_t c = 0; c < CHANNEL_COUNT; c++) {
    const Channel &ch = CHANNELS[c];
    if (ch.attach == ATTACH_DIGITAL) {
      uint8_t bits = 0;
      for (uint8_t k = 0; k < ch.count; k++) {
        if (digitalRead(SENSOR_PINS[ch.first + k]) == LOW) bits |= (uint8_t)(1u << (k & 7));
        if ((k & 7) == 7 || k + 1 == ch.count) {
          out[n++] = bits;
          bits = 0;
        }
      }
      continue;
    }
    for (uint8_t k = 0; k < ch.count; k++) {
      uint32_t v;
      if (ch.attach == ATTACH_ANALOG) {
        v = (uint32_t)analogRead(SENSOR_PINS[ch.first + k]);
        if (ch.width == 1) v >>= 2;
      } else {
        v = (uint32_t)counter_value(ch.first + k);  // truncated below: 16-bit counters wrap
      }
      if (ch.width == 1) {
        out[n++] = (uint8_t)v;
      } else if (ch.width == 2) {
        put_u16(&out[n], (uint16_t)v);
        n += 2;
      } else {
        put_u32(&out[n], v);
        n += 4;
      }
    }
  }
  return n;
}

static void send_sensors(uint32_t now) {
  put_u32(&tx_body[0], now);
  tx_body[4] = flags();
  uint8_t n = read_sensors(&tx_body[5]);
  send_packet(TYPE_SENSORS, 5 + n);
}

// ---- motors ------------------------------------------------------------------------------------------------
static void drive(const MotorPins &m, int16_t value) {
  if (value > MOTOR_SCALE) value = MOTOR_SCALE;
  if (value < -MOTOR_SCALE) value = -MOTOR_SCALE;
  if (m.reversed) value = -value;
  uint8_t duty = (uint8_t)(((int32_t)(value < 0 ? -value : value) * 255 + MOTOR_SCALE / 2) / MOTOR_SCALE);
  // Direction pins change before the duty so a reversal never drives the old way at new power.
  digitalWrite(m.dir_a, value > 0 ? HIGH : LOW);
  if (m.dir_b != NO_PIN) digitalWrite(m.dir_b, value < 0 ? HIGH : LOW);
  analogWrite(m.pwm, duty);
}

static void motors_set(int16_t left, int16_t right) {
  drive(MOTOR_LEFT, left);
  drive(MOTOR_RIGHT, right);
  motor_active = (left != 0 || right != 0);
}

static void motors_stop() { motors_set(0, 0); }

static void motor_begin(const MotorPins &m) {
  pinMode(m.dir_a, OUTPUT);
  if (m.dir_b != NO_PIN) pinMode(m.dir_b, OUTPUT);
  pinMode(m.pwm, OUTPUT);
}

// ---- receiving --------------------------------------------------------------------------------------------
static uint16_t get_u16(const uint8_t *p) { return (uint16_t)p[0] | ((uint16_t)p[1] << 8); }

static void handle_packet(const uint8_t *packet, uint8_t len) {
  if (len < HEADER + 2) {
    rx_length_errors++;
    return;
  }
  uint8_t head_len = len - 2;
  if (crc16_ccitt(packet, head_len) != get_u16(&packet[head_len])) {
    rx_crc_errors++;
    return;
  }
  uint8_t type = packet[0];
  const uint8_t *body = &packet[HEADER];
  uint8_t body_len = head_len - HEADER;
  switch (type) {
    case TYPE_HELLO:
      if (body_len != 0) break;
      rx_frames_ok++;
      send_manifest();
      return;
    case TYPE_CONFIG: {
      if (body_len != 4) break;
      rx_frames_ok++;
      uint16_t period = get_u16(&body[0]);
      uint16_t timeout = get_u16(&body[2]);
      report_period_ms = period < MIN_REPORT_PERIOD_MS ? MIN_REPORT_PERIOD_MS : period;
      motor_timeout_ms = timeout == 0 ? DEFAULT_MOTOR_TIMEOUT_MS : timeout;
      configured = true;
      send_ack(TYPE_CONFIG);
      last_report_ms = millis();  // the new cadence starts at the ACK
      return;
    }
    case TYPE_MOTOR:
      if (body_len != 4) break;
      rx_frames_ok++;
      motors_set((int16_t)get_u16(&body[0]), (int16_t)get_u16(&body[2]));
      last_motor_ms = millis();
      motor_timed_out = false;
      return;
    default:
      rx_unknown_types++;
      return;
  }
  rx_length_errors++;
}

static void rx_byte(uint8_t b) {
  if (b != 0x00) {
    if (rx_overflow) return;  // discard until the next delimiter
    if (rx_len < MAX_FRAME) {
      rx_buf[rx_len++] = b;
    } else {
      rx_overflow = true;
      rx_oversize++;
    }
    return;
  }
  if (!rx_overflow && rx_len > 0) {
    uint8_t packet[MAX_PACKET];
    int16_t n = cobs_decode(rx_buf, rx_len, packet, sizeof packet);
    if (n == -1) {
      rx_cobs_errors++;
    } else if (n < 0) {
      rx_length_errors++;
    } else {
      handle_packet(packet, (uint8_t)n);
    }
  }
  rx_len = 0;
  rx_overflow = false;
}

// ---- Arduino entry points ------------------------------------------------------------------------------------
void setup() {
  motor_begin(MOTOR_LEFT);
  motor_begin(MOTOR_RIGHT);
  motors_stop();
  for (uint8_t c = 0; c < CHANNEL_COUNT; c++) {
    if (CHANNELS[c].attach != ATTACH_DIGITAL) continue;
    for (uint8_t k = 0; k < CHANNELS[c].count; k++) pinMode(SENSOR_PINS[CHANNELS[c].first + k], INPUT_PULLUP);
  }
  counters_begin();
  set_sleep_mode(SLEEP_MODE_IDLE);
  Serial.begin(SERIAL_BAUD);
  send_manifest();
  last_motor_ms = millis();
  last_report_ms = millis();
}

void loop() {
  while (Serial.available() > 0) rx_byte((uint8_t)Serial.read());

  uint32_t now = millis();
  if (!motor_timed_out && (uint32_t)(now - last_motor_ms) >= motor_timeout_ms) {
    motors_stop();
    motor_timed_out = true;
  }
  if ((uint32_t)(now - last_report_ms) >= report_period_ms) {
    // Keep the cadence, but after a long stall start afresh rather than sending a burst.
    last_report_ms += report_period_ms;
    if ((uint32_t)(now - last_report_ms) >= report_period_ms) last_report_ms = now;
    send_sensors(now);
  }
  // Until the next interrupt: timer 0's overflow (every 1.024 ms, it keeps millis()), a byte
  // on the UART, a counter edge. A byte that came just before sleeping waits at most 1 ms.
  sleep_mode();
}
