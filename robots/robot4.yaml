# robot4: the light-seeking robot of Team 4's 2003 project (see docs/robot4.md).
# Four behaviours, each its own task; strict priority arbitration; differential drive.
robot: robot4
description: Finds the lit bulb, goes to it, never touches a bucket, gets itself unstuck.

body:
  radius_m: 0.12          # round chassis
  wheel_base_m: 0.20      # distance between the two powered wheels
  mass_kg: 1.5
  max_speed_m_s: 0.25     # wheel surface speed at full power
  max_force_n: 12.0       # the drive stalls against anything it cannot push

sensors:
  # Four light sensors on the front of the robot (+ angles are to the left).
  light: {kind: light, count: 4, angles_deg: [-50, -15, 15, 50], rate_hz: 20}
  # Two optical rangefinders mounted high on the front: they see buckets, not rocks. With no
  # mount given, each sits on the front edge, looking out along its angle; 30 degrees out,
  # so that together they cover the body's width a little ahead (narrower beams that see a
  # bucket dead ahead at the threshold miss the ones beside the shoulders: docs/robot4.md).
  range: {kind: rangefinder, count: 2, angles_deg: [30, -30], mount_height_m: 0.30, rate_hz: 20}
  # Encoder on the passive wheel: it turns only when the robot really moves.
  encoder: {kind: wheel_encoder, ticks_per_m: 400, rate_hz: 10}

motor:
  rate_hz: 20
  moves:
    forward:       [0.8, 0.8]    # both motors forward at the same power
    arc_left:      [0.35, 0.8]   # differential powers: an arc
    arc_right:     [0.8, 0.35]
    spin_left:     [-0.6, 0.6]   # one forward, one backward: spin in place
    spin_right:    [0.6, -0.6]
    back_arc_left: [0.0, -0.8]   # one motor off, the other in reverse: arc backwards
    back_arc_right: [-0.8, 0.0]
  duty:
    # While goal seeking dominates, both motors are off on every third iteration,
    # so that the robot does not overshoot the target.
    - {behaviour: goal_seeking, off_every: 3}

behaviours:
  - name: bucket_avoidance
    type: proximity_avoid
    priority: 40
    inputs: {range: range}
    params: {threshold_m: 0.40, clear_m: 0.50, turn_past_s: 0.4, left_sensors: [0], right_sensors: [1]}
  - name: slip_recovery
    type: slip_recovery
    priority: 30
    # The range input tells it on which side a bucket was last seen (see docs/robot4.md).
    inputs: {encoder: encoder, drive: motor, range: range}
    params:
      poll_interval_s: 0.5
      min_ticks: 4
      spin_s: 1.0
      back_arc_s: 1.0
      recent_s: 6.0
      # Away from an obstacle on the left: spin right, or arc back pivoting on the left wheel
      # (its nose swings right); and the mirror image for one on the right.
      spin_away: {left: spin_right, right: spin_left}
      back_arc_away: {left: back_arc_left, right: back_arc_right}
      # Stuck again and again in one place: after the (short, blind) back arc, spin away
      # 1.5 s. A round body spinning in place sweeps nothing new; a back arc's rear sweeps
      # floor no beam has looked at (docs/robot4.md, B).
      cycle_spin_s: 1.5
  - name: goal_seeking
    type: light_seek
    priority: 20
    inputs: {light: light}
    # Ambient light is estimated from the readings as the robot moves (docs/robot4.md, E):
    # light 0.015 above it, with the sensors 0.012 apart, is a bulb in view, in any room (a
    # bulb of power 1 within about 2.5 m; the smoothed readings' noise is about 0.002).
    params: {ambient: estimate, above_ambient: 0.015, contrast: 0.012, moves: [arc_right, forward, forward, arc_left]}
  - name: random_walk
    type: random_walk
    priority: 10
    # Spins of 0.3-0.8 s (turns of about 25-65 degrees; up to 1.5 s turned up to 125): the
    # straighter walk crosses a 5-8 m room, whose far bulb is seen only within 2-3 m
    # (docs/robot4.md, "robot4 in large rooms").
    params: {forward_s: [2.0, 6.0], spin_s: [0.3, 0.8]}

backend: {type: sim, arena: ../sims/arena.yaml}
# The other backends robot4 runs on (docs/configuration.md, backend): `subsume run
# robots/robot4.yaml --backend TYPE` takes the settings of TYPE from here.
backends:
  # A Raspberry Pi 4 with an L298N and an MCP3008 (docs/hardware.md, "Raspberry Pi GPIO");
  # `--backend gpio --mock-pins` runs it on gpiozero's mock pins, with the simulator behind.
  - type: gpio
    board: pi4b
    motors:
      left:  {forward: GPIO17, backward: GPIO27, enable: GPIO22}   # L298N IN1, IN2, ENA
      right: {forward: GPIO23, backward: GPIO24, enable: GPIO25}   # L298N IN3, IN4, ENB
    adc: {chip: MCP3008}                           # on SPI0: GPIO8 (CE0), GPIO9-11
    sensors:
      light: {device: adc, channels: [0, 1, 2, 3]}   # photo-sensor dividers
      range: {device: adc, channels: [4, 5]}         # Sharp GP2D12 outputs
      encoder: {device: rotary_encoder, pins: [[GPIO5, GPIO6]]}  # passive wheel, A and B
  # An Uno running the stock StandardFirmata, wired as hardware says below (docs/hardware.md,
  # "StandardFirmata"); `subsume emulate ROBOT --firmata` is one without a board.
  - {type: firmata, port: /dev/ttyACM0, baud: 57600}

# The board and its wiring, for `subsume firmware robots/robot4.yaml -o DIR` (docs/hardware.md).
# An Arduino Uno with an L298N dual H-bridge; element order as in sensors: above.
hardware:
  board: uno
  sensors:
    light: {pins: [A0, A1, A2, A3]}        # photo-sensor dividers, raw 10-bit ADC of 0..5 V
    range: {pins: [A4, A5]}                # Sharp GP2D12 analogue outputs
    encoder: {pins: [D2], direction_pins: [D4]}  # INT0 counts rising edges; D4 LOW counts down
  motor:
    left:  {pwm_pin: D5, direction_pins: [D7, D8]}   # L298N ENA, IN1, IN2
    right: {pwm_pin: D6, direction_pins: [D9, D10]}  # L298N ENB, IN3, IN4
