# The learned layer with robot4's goal seeking and no shield: what the two do when no
# safety layer above them can take over (the comparison in docs/learning.md). Not a robot
# to run near buckets.
robot: robot4_learned_bare
description: the policy trained in subsume/LightSeek-v0 under robot4's goal seeking, with no shield.

body:
  radius_m: 0.12          # round chassis
  wheel_base_m: 0.20      # distance between the two powered wheels
  mass_kg: 1.5
  max_speed_m_s: 0.25     # wheel surface speed at full power
  max_force_n: 12.0       # the drive stalls against anything it cannot push

sensors:
  # Four light sensors on the front of the robot (+ angles are to the left).
  light: {kind: light, count: 4, angles_deg: [-50, -15, 15, 50], rate_hz: 20}
  # robot4's two optical rangefinders, 30 degrees out, and a third straight ahead: the two
  # alone see a bucket dead ahead only a centimetre before the body touches it (their beams
  # pass either side of it), and a shield cannot keep clear of what no beam sees
  # (docs/learning.md, "What it does on held-out rooms").
  range: {kind: rangefinder, count: 3, angles_deg: [30, 0, -30], mount_height_m: 0.30, rate_hz: 20}
  # Encoder on the passive wheel: it turns only when the robot really moves.
  encoder: {kind: wheel_encoder, ticks_per_m: 400, rate_hz: 10}
  # The shielded robot's IMU, for the same observation (the policy scales it by 0).
  imu: {kind: heading, reference: start, rate_hz: 20}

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

behaviours:
  # robot4's hand-written goal seeking stays: it steers to a bulb once one is in view
  # (estimating the room's ambient light as it goes, which a memoryless policy cannot), and
  # the learned layer below it does the rest: finding one (robot4's random walk's place).
  - name: goal_seeking
    type: light_seek
    priority: 20
    inputs: {light: light}
    params: {ambient: estimate, above_ambient: 0.015, contrast: 0.012, moves: [arc_right, forward, forward, arc_left]}
  # The learned layer: the policy trained by train.py in subsume/LightSeek-v0, under the
  # same layers it was trained under. It observes every sensor, in the file's order.
  - name: learned
    type: policy
    priority: 10
    inputs: {light: light, range: range, encoder: encoder, heading: imu}
    params: {file: policy.npz}

backend: {type: sim, arena: ../../sims/arena.yaml}
