# robot4_explorer: robot4 and the Brooks layers that rooms beyond the open ones call for
# (docs/robot4.md, "The explorer"). robot4's four layers are as they are in robot4.yaml; a
# search layer below goal seeking follows walls when no light is in view, with three more
# rangefinders to follow them by.
robot: robot4_explorer
description: robot4, and a wall-following search through corridors, doorways and large rooms.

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
  # Three more rangefinders, as high as robot4's: to the left, ahead and to the right, for
  # the search layer to follow walls by (and see a bucket dead ahead).
  walls: {kind: rangefinder, count: 3, angles_deg: [80, 0, -80], mount_height_m: 0.30, rate_hz: 20}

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
  # Rear guard: a back arc (robot4's slip recovery) swings the blind rear out to one side;
  # toward a side whose 80-degree beam saw something near in the last 3 s, spin away in
  # place instead (a round body spinning sweeps nothing new).
  - name: rear_guard
    type: rear_guard
    priority: 35
    inputs: {range: walls, drive: motor}
    params: {left_sensor: 0, right_sensor: 2, near_m: 0.25, memory_s: 3.0, hold_s: 1.0}
  # Passage: in a corridor or a doorway both of robot4's beams see a wall, and bucket
  # avoidance would spin there for good; with nothing dead ahead, drive on through. It
  # inhibits bucket avoidance while it drives (wires: below), and goal seeking, above it,
  # steers when a bulb is in view.
  - name: passage
    type: passage
    priority: 18
    inputs: {range: range, ahead: walls, drive: motor}
    # narrow_m is beyond the beams' 0.8 m range: it drives on in the open too, wherever
    # nothing is near. It lets go with something beside a shoulder (the 80-degree beams).
    # A turn bucket avoidance has begun is its own to finish (the wire would cut it short),
    # unless it lasts over 1.5 s (robot4 turns away from a bucket in 0.6 s, median; 93-98%
    # of its turns end within 1.5 s: a longer one is the spin in a passage), or a wall runs
    # alongside: a 30-degree beam and the 80-degree beam on its side both under 0.65 m (a
    # bucket is too small for both; beams that see nothing read 0.7-0.8 m).
    params: {left_sensor: 0, right_sensor: 1, ahead_sensor: 1, side_sensors: [0, 2], side_clear_m: 0.15, side_near_m: 0.3, narrow_m: 0.9, too_close_m: 0.4, ahead_clear_m: 0.55, yield_to: [bucket_avoidance], yield_s: 1.5, wall_m: 0.65}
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
  # Ahead: a bucket dead ahead passes between robot4's beams at 30 degrees until it is at the
  # body; the beam straight ahead sees it. Spin away (right) when it reads under 0.25 m, above
  # goal seeking, which would drive on into it, and below slip recovery.
  - name: ahead_avoidance
    type: proximity_avoid
    priority: 25
    inputs: {range: walls}
    params: {threshold_m: 0.25, clear_m: 0.35, turn_past_s: 0.3, left_sensors: [1], right_sensors: [1]}
  # Search: with no light in view, follow a wall (either side) for a while, then leave it to
  # the random walk; through corridors and doorways a wall leads on to the next room.
  - name: search
    type: wall_follow
    priority: 15
    inputs: {range: walls}
    params: {side: either, target_m: 0.35, acquire_m: 0.5, lose_m: 0.8, front_m: 0.45, cruise_power: 0.7, follow_s: [20, 40], ignore_s: 6.0}
  - name: random_walk
    type: random_walk
    priority: 10
    # robot4's random walk, as in robots/robot4.yaml (spins of 0.3-0.8 s).
    params: {forward_s: [2.0, 6.0], spin_s: [0.3, 0.8]}

backend: {type: sim, arena: ../sims/arena.yaml}

wires:
  # While the passage layer drives, bucket avoidance's spin is silenced; the passage layer
  # itself lets go as soon as a side beam is under bucket avoidance's threshold, and stays
  # out while bucket avoidance turns (up to its yield_s).
  - inhibit: {by: passage, of: bucket_avoidance}
