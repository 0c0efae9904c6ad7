# One robot of the swarm: Brooks' layers, Mataric's basic behaviours (M. J. Mataric,
# "Designing and understanding adaptive group behavior", Adaptive Behavior 4(1), 1995).
# From the top: avoid obstacles, keep off the nearest neighbour (dispersion), home on the
# lit lamp, close in on the others (aggregation), wander. Runs alone too (it then sees no
# neighbours): subsume run examples/07_swarm/swarm_robot.yaml
robot: swarmer
description: A small round robot with a range-and-bearing ring, layered Brooks/Mataric style.
plugins: [swarm_layers]

body: {radius_m: 0.08, wheel_base_m: 0.14, mass_kg: 0.6, max_speed_m_s: 0.25, max_force_n: 6.0}

sensors:
  range: {kind: rangefinder, count: 2, angles_deg: [30, -30], mount_height_m: 0.10, rate_hz: 10}
  light: {kind: light, count: 4, angles_deg: [-50, -15, 15, 50], rate_hz: 10}
  neighbours: {kind: neighbours, range_m: 1.2, rate_hz: 5}

motor:
  rate_hz: 10
  moves:
    forward:    [0.8, 0.8]
    arc_left:   [0.35, 0.8]
    arc_right:  [0.8, 0.35]
    spin_left:  [-0.6, 0.6]
    spin_right: [0.6, -0.6]

behaviours:
  - name: avoidance
    type: proximity_avoid
    priority: 50
    inputs: {range: range}
    params: {threshold_m: 0.20, clear_m: 0.28, turn_past_s: 0.2}
  - name: dispersion
    type: disperse
    priority: 40
    inputs: {neighbours: neighbours}
    params: {too_close_m: 0.35}
  - name: homing
    type: light_seek
    priority: 30
    inputs: {light: light}
    params: {ambient: estimate, above_ambient: 0.03, contrast: 0.02, moves: [arc_right, forward, forward, arc_left]}
  - name: aggregation
    type: aggregate
    priority: 20
    inputs: {neighbours: neighbours}
    params: {too_far_m: 0.6}
  - name: wander
    type: random_walk
    priority: 10
    params: {forward_s: [1.0, 3.0], spin_s: [0.3, 1.0]}

backend: {type: sim, arena: swarm.yaml}
