// robot4 reference firmware for an Arduino Uno (ATmega328P, 16 MHz).
//
// Speaks subsume wire protocol v1 (docs/serial-protocol.md) at 115200 baud 8N1:
//   frame = COBS(type:u8 | seq:u8 | body | crc:u16 LE) followed by 0x00,
//   crc   = CRC-16/CCITT-FALSE over type|seq|body.
// Sends HELLO at boot and on request, answers CONFIG with ACK, streams SENSORS every report
// period (20 ms until configured), drives an L298N-style dual H-bridge from MOTOR frames and
// stops the motors when no valid MOTOR frame arrived within the motor timeout (250 ms default).
// The pin map is in firmware/README.md.

#include <Arduino.h>
#include <util/atomic.h>

// ---- protocol constants (keep in step with subsume/backends/serial/protocol.py) ----------------
#define FW_MAJOR 1
#define FW_MINOR 0

#define TYPE_HELLO 0x01
#define TYPE_CONFIG 0x02
#define TYPE_MOTOR 0x03
#define TYPE_SENSORS 0x04
#define TYPE_ACK 0x05

#define CAP_ENCODER (1u << 0)
#define CAP_MOTOR_TIMEOUT (1u << 1)
#define CAPABILITIES (CAP_ENCODER | CAP_MOTOR_TIMEOUT)

#define FLAG_MOTOR_TIMEOUT (1u << 0)
#define FLAG_CONFIGURED (1u << 1)
#define FLAG_MOTOR_ACTIVE (1u << 2)

#define MAX_PACKET 64  // decoded type|seq|body|crc
#define MAX_FRAME 80   // encoded bytes buffered before a delimiter
#define MOTOR_SCALE 1000

#define DEFAULT_REPORT_PERIOD_MS 20
#define MIN_REPORT_PERIOD_MS 5
#define DEFAULT_MOTOR_TIMEOUT_MS 250

#define LIGHT_COUNT 4
#define RANGE_COUNT 2

// ---- pin map (L298N-style dual H-bridge) -------------------------------------------------------
#define PIN_ENA 5  // left motor PWM (timer0, OC0B)
#define PIN_IN1 7  // left motor direction A
#define PIN_IN2 8  // left motor direction B
#define PIN_ENB 6  // right motor PWM (timer0, OC0A)
#define PIN_IN3 9  // right motor direction A
#define PIN_IN4 10 // right motor direction B
#define PIN_ENCODER_A 2   // passive-wheel encoder, INT0, counts on rising edges
#define PIN_ENCODER_DIR 4 // optional direction channel: HIGH (or unconnected) counts up, LOW down

static const uint8_t LIGHT_PINS[LIGHT_COUNT] = {A0, A1, A2, A3};
static const uint8_t RANGE_PINS[RANGE_COUNT] = {A4, A5};

// ---- state ----------------------------------------------------------------------------------------
static volatile int32_t encoder_ticks = 0;

static uint16_t report_period_ms = DEFAULT_REPORT_PERIOD_MS;
static uint16_t motor_timeout_ms = DEFAULT_MOTOR_TIMEOUT_MS;
static bool configured = false;
static bool motor_timed_out = false;
static bool motor_active = false;
static uint32_t last_motor_ms = 0;
static uint32_t last_report_ms = 0;
static uint8_t tx_seq = 0;

static uint8_t rx_buf[MAX_FRAME];
static uint8_t rx_len = 0;
static bool rx_overflow = false;

// Receive diagnostics; not on the wire in protocol v1, visible in a debugger or simulator.
static uint16_t rx_frames_ok = 0;
static uint16_t rx_oversize = 0;
static uint16_t rx_cobs_errors = 0;
static uint16_t rx_crc_errors = 0;
static uint16_t rx_length_errors = 0;
static uint16_t rx_unknown_types = 0;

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

static void send_packet(uint8_t type, const uint8_t *body, uint8_t body_len) {
  uint8_t packet[MAX_PACKET];
  uint8_t frame[MAX_PACKET + 2];
  uint8_t n = 0;
  packet[n++] = type;
  packet[n++] = tx_seq++;
  for (uint8_t i = 0; i < body_len; i++) packet[n++] = body[i];
  put_u16(&packet[n], crc16_ccitt(packet, n));
  n += 2;
  uint8_t m = cobs_encode(packet, n, frame);
  frame[m++] = 0x00;
  Serial.write(frame, m);
}

static void send_hello() {
  uint8_t body[6];
  body[0] = FW_MAJOR;
  body[1] = FW_MINOR;
  put_u16(&body[2], CAPABILITIES);
  body[4] = LIGHT_COUNT;
  body[5] = RANGE_COUNT;
  send_packet(TYPE_HELLO, body, sizeof body);
}

static void send_ack(uint8_t acked_type) {
  send_packet(TYPE_ACK, &acked_type, 1);
}

static void send_sensors(uint32_t now) {
  uint8_t body[21];
  uint8_t n = 0;
  put_u32(&body[n], now);
  n += 4;
  for (uint8_t i = 0; i < LIGHT_COUNT; i++, n += 2) put_u16(&body[n], analogRead(LIGHT_PINS[i]));
  for (uint8_t i = 0; i < RANGE_COUNT; i++, n += 2) put_u16(&body[n], analogRead(RANGE_PINS[i]));
  int32_t ticks;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { ticks = encoder_ticks; }  // 4-byte read: not atomic on AVR
  put_u32(&body[n], (uint32_t)ticks);
  n += 4;
  uint8_t flags = 0;
  if (motor_timed_out) flags |= FLAG_MOTOR_TIMEOUT;
  if (configured) flags |= FLAG_CONFIGURED;
  if (motor_active) flags |= FLAG_MOTOR_ACTIVE;
  body[n++] = flags;
  send_packet(TYPE_SENSORS, body, n);
}

// ---- motors ------------------------------------------------------------------------------------------------
static void drive_channel(uint8_t pwm_pin, uint8_t dir_a, uint8_t dir_b, int16_t value) {
  if (value > MOTOR_SCALE) value = MOTOR_SCALE;
  if (value < -MOTOR_SCALE) value = -MOTOR_SCALE;
  uint8_t duty = (uint8_t)(((int32_t)(value < 0 ? -value : value) * 255 + MOTOR_SCALE / 2) / MOTOR_SCALE);
  // Direction pins change before the duty so a reversal never drives the old way at new power.
  digitalWrite(dir_a, value > 0 ? HIGH : LOW);
  digitalWrite(dir_b, value < 0 ? HIGH : LOW);
  analogWrite(pwm_pin, duty);
}

static void motors_set(int16_t left, int16_t right) {
  drive_channel(PIN_ENA, PIN_IN1, PIN_IN2, left);
  drive_channel(PIN_ENB, PIN_IN3, PIN_IN4, right);
  motor_active = (left != 0 || right != 0);
}

static void motors_stop() { motors_set(0, 0); }

// ---- receiving --------------------------------------------------------------------------------------------
static uint16_t get_u16(const uint8_t *p) { return (uint16_t)p[0] | ((uint16_t)p[1] << 8); }

static void handle_packet(const uint8_t *packet, uint8_t len) {
  if (len < 4) {
    rx_length_errors++;
    return;
  }
  uint8_t head_len = len - 2;
  if (crc16_ccitt(packet, head_len) != get_u16(&packet[head_len])) {
    rx_crc_errors++;
    return;
  }
  uint8_t type = packet[0];
  const uint8_t *body = &packet[2];
  uint8_t body_len = head_len - 2;
  switch (type) {
    case TYPE_HELLO:
      if (body_len != 0) break;
      rx_frames_ok++;
      send_hello();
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

// ---- encoder ------------------------------------------------------------------------------------------------
static void encoder_isr() {
  if (PIND & _BV(PIN_ENCODER_DIR)) {  // D4 is PD4 on the Uno
    encoder_ticks++;
  } else {
    encoder_ticks--;
  }
}

// ---- Arduino entry points ------------------------------------------------------------------------------------
void setup() {
  pinMode(PIN_IN1, OUTPUT);
  pinMode(PIN_IN2, OUTPUT);
  pinMode(PIN_IN3, OUTPUT);
  pinMode(PIN_IN4, OUTPUT);
  pinMode(PIN_ENA, OUTPUT);
  pinMode(PIN_ENB, OUTPUT);
  motors_stop();
  pinMode(PIN_ENCODER_A, INPUT_PULLUP);
  pinMode(PIN_ENCODER_DIR, INPUT_PULLUP);
  attachInterrupt(digitalPinToInterrupt(PIN_ENCODER_A), encoder_isr, RISING);
  Serial.begin(115200);
  send_hello();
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
}
