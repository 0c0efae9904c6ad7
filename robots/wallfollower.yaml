# wallfollower: a small explorer that finds its way round a building by following walls.
# Four behaviours, strict priority: escape (bumper) > avoid > follow wall > wander.
# Its mission, measured by tests/integration/test_wallfollower_mission.py in sims/maze.yaml:
# in 300 s it visits all four rooms and most of the floor's 0.25 m cells, and never stalls.
robot: wallfollower
description: Follows walls through doorways from room to room; a bumper gets it off low rocks.

body:
  radius_m: 0.09          # smaller than robot4: doorways are 0.6 m
  wheel_base_m: 0.15
  mass_kg: 0.8
  max_speed_m_s: 0.30
  max_force_n: 8.0

sensors:
  # Three rangefinders, mounted low (0.12 m) so that they see the maze's 0.30 m walls:
  # left-front, straight ahead, right-front (+ angles are to the left).
  range: {kind: rangefinder, count: 3, angles_deg: [60, 0, -60], mount_height_m: 0.12, rate_hz: 20}
  # A front bumper with a left and a right switch: it feels what the rangefinders miss.
  bump: {kind: bump, arc_deg: 180, both_within_deg: 10, rate_hz: 50}

motor:
  rate_hz: 20
  moves:
    forward:    [0.7, 0.7]
    back:       [-0.5, -0.5]
    spin_left:  [-0.5, 0.5]
    spin_right: [0.5, -0.5]

behaviours:
  - name: escape
    type: bump_escape
    priority: 40
    inputs: {bump: bump}
    params: {back_s: 0.4, turn_s: [0.4, 0.9], recent_s: 3.0}
  - name: avoid
    type: proximity_avoid
    priority: 30
    inputs: {range: range}
    # The front sensor counts on both sides: a wall dead ahead turns the robot right.
    params: {threshold_m: 0.15, clear_m: 0.22, left_sensors: [0, 1], right_sensors: [1, 2], turn_past_s: 0.2}
  - name: follow_wall
    type: wall_follow
    priority: 20
    inputs: {range: range}
    params: {side: either, target_m: 0.20, acquire_m: 0.40, lose_m: 0.60, front_m: 0.30, follow_s: [15, 30], ignore_s: 10.0}
  - name: wander
    type: random_walk
    priority: 10
    params: {forward_s: [2.0, 6.0], spin_s: [0.3, 1.2]}

backend: {type: sim, arena: ../sims/maze.yaml}
# The other backends it runs on (docs/configuration.md, backend): `--backend TYPE`.
backends:
  # A Raspberry Pi with a DRV8835 in phase/enable mode and an MCP3008 (docs/hardware.md);
  # `--backend gpio --mock-pins` runs it on gpiozero's mock pins, with the simulator behind.
  - type: gpio
    board: pi4b
    motors:
      left:  {driver: phase_enable, phase: GPIO5, enable: GPIO12}   # DRV8835 APHASE, AENABLE
      right: {driver: phase_enable, phase: GPIO6, enable: GPIO13}   # BPHASE, BENABLE
    adc: {chip: MCP3008}                           # on SPI0: GPIO8 (CE0), GPIO9-11
    sensors:
      range: {device: adc, channels: [0, 1, 2]}      # left-front, ahead, right-front GP2D12s
      bump: {device: button, pins: [GPIO26, GPIO16]} # left, right switch to ground
  # An Uno running the stock StandardFirmata, wired as hardware says below (docs/hardware.md,
  # "StandardFirmata"); `subsume emulate ROBOT --firmata` is one without a board.
  - {type: firmata, port: /dev/ttyACM0, baud: 57600}

# The board and its wiring, for `subsume firmware robots/wallfollower.yaml -o DIR`
# (docs/hardware.md): an Arduino Uno with an L298N dual H-bridge.
hardware:
  board: uno
  sensors:
    range: {pins: [A0, A1, A2]}   # left-front, ahead, right-front: Sharp GP2D12 outputs
    bump: {pins: [D3, D4]}        # left, right switch to ground (active low, pull-up)
  motor:
    left:  {pwm_pin: D5, direction_pins: [D7, D8]}   # L298N ENA, IN1, IN2
    right: {pwm_pin: D6, direction_pins: [D9, D10]}  # L298N ENB, IN3, IN4
