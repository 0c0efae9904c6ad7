# The shield alone: the layers that stay above a learned layer, with nothing under them.
# train.py trains in subsume/LightSeek-v0 on this file (the agent goes under its layers);
# robot.yaml is this file with the trained layer added (docs/learning.md).
robot: robot4_shield
description: keep clear, bucket avoidance and slip recovery, over whatever drives below.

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
  # An IMU's yaw (from the start heading): how far the body really turned, which keep
  # clear's memory needs (the drive's powers say how far it meant to turn; wedged against a
  # rock, it does not). The learned layer does not look at it.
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
  # The shield's memory: what the rangefinders saw stays out of reach, whatever the layers
  # below ask for (robot4's beams see nothing beside its shoulders; docs/learning.md). No
  # beam looks behind, so the layers below (slip recovery's back arc too) may not reverse:
  # after one period backwards it drives forward as far again (max_reverse_m: 0).
  - name: keep_clear
    type: keep_clear
    priority: 50
    inputs: {range: range, drive: motor, encoder: encoder, heading: imu}
    # What let the learned layer through (docs/learning.md): a bucket nearer a beam than it
    # reads (a Sharp rangefinder's curve folds back under 0.10 m: fold_back_m); a body
    # pushed along a wall slides where neither the passive wheel nor the IMU sees
    # (slide_max_m); a body wedged beside a bucket for a minute forgot it (points are now
    # forgotten by travel, memory_m, not by time); a drive out against a wall went nowhere
    # for a minute (unstick_s: after 1 s without headway it turns first), and one with a
    # bucket just behind the lateral axis slid along the wall into it (behind_deg: 135).
    # Only readings nearer than 0.6 m are remembered (seen_m): with nothing in view a
    # reading's 0.02 V of noise puts it under 0.7 m once in 140 readings (a point where
    # nothing is, which the body then turns from), under 0.6 m about never (5.7 sigma).
    # A body whose wheels the layers below turn for a second while the encoder and the IMU
    # see under a quarter of it is held by what no beam sees, and may be pushed along it:
    # a point goes where it pushed (held_s), and it turns from it as from a bucket.
    # Each point is taken for the near face of a bucket 0.08 m in radius (bucket_radius_m):
    # a body arcing past a bucket meets it on a side no beam saw.
    params: {body_radius_m: 0.12, wheel_base_m: 0.20, max_speed_m_s: 0.25, angles_deg: [30, 0, -30], ticks_per_m: 400, max_reverse_m: 0.0,
             seen_m: 0.6, held_s: 1.0, bucket_radius_m: 0.08,
             fold_back_m: 0.10, slide_max_m: 0.15, memory_s: null, memory_m: 6.0, unstick_s: 1.0,
             behind_deg: 135.0}
  - name: bucket_avoidance
    type: proximity_avoid
    priority: 40
    inputs: {range: range}
    params: {threshold_m: 0.40, clear_m: 0.50, turn_past_s: 0.3, left_sensors: [0], right_sensors: [2]}
  - name: slip_recovery
    type: slip_recovery
    priority: 30
    # The range input tells it on which side a bucket was last seen (see docs/robot4.md).
    inputs: {encoder: encoder, drive: motor, range: range}
    params:
      left_sensors: [0]      # the left beam (30 degrees); the middle one is on neither side
      right_sensors: [2]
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
backend: {type: sim, arena: ../../sims/arena.yaml}
