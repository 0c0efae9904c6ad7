# Levels 0 and 1 of Brooks' mobile robot (R. A. Brooks, "A robust layered control system for
# a mobile robot", IEEE Journal of Robotics and Automation, 1986), as a subsumption network:
# four behaviours and two wires. Draw it with: subsume graph examples/05_brooks_network/brooks.yaml -o net.svg
#
# Level 0 keeps the robot from harm: 'runaway' turns away from anything close (Brooks'
# feelforce -> runaway -> turn), 'collide' halts the robot when something is dead ahead.
# Level 1 makes it wander: 'wander' heads somewhere new every few seconds, 'avoid' steers
# around obstacles on the way, and its output suppresses runaway's (Brooks' node S on the
# wire from runaway to turn), so that level 1 subsumes level 0 without changing it.
robot: brooks
description: Brooks' level-0/level-1 wander-and-avoid network, with a suppressor and an inhibitor.

sensors:
  # Brooks' ring of sonars, here three rangefinders mounted low enough to see the walls.
  sonar: {kind: rangefinder, count: 3, angles_deg: [45, 0, -45], mount_height_m: 0.10, rate_hz: 20}

motor:
  rate_hz: 20
  trigger: on_change         # a takeover reaches the motors when the reading arrives
  moves:
    forward:    [0.6, 0.6]
    veer_left:  [-0.2, 0.6]
    veer_right: [0.6, -0.2]
    spin_left:  [-0.5, 0.5]
    spin_right: [0.5, -0.5]

behaviours:
  # Level 0 -----------------------------------------------------------------------------
  - name: runaway
    type: proximity_avoid
    priority: 30
    inputs: {range: sonar}
    # The middle sonar counts as the left one: something dead ahead is turned from to the right.
    params: {threshold_m: 0.25, clear_m: 0.35, turn_past_s: 0.2, left_sensors: [0, 1], right_sensors: [2]}
  - name: collide
    type: proximity_avoid
    priority: 5
    inputs: {range: sonar}
    # Halt: both of its "turns" are the stop move; what matters is that it speaks.
    params: {threshold_m: 0.18, clear_m: 0.22, turn_past_s: 0.0, left_sensors: [1], right_sensors: [1],
             spin_left_move: stop, spin_right_move: stop}
  # Level 1 -----------------------------------------------------------------------------
  - name: avoid
    type: proximity_avoid
    priority: 20
    inputs: {range: sonar}
    params: {threshold_m: 0.4, clear_m: 0.5, turn_past_s: 0.3, left_sensors: [0, 1], right_sensors: [2],
             spin_left_move: veer_left, spin_right_move: veer_right}
  - name: wander
    type: random_walk
    priority: 10
    params: {forward_s: [2.0, 6.0], spin_s: [0.3, 1.2]}

wires:
  # Level 1's avoid takes runaway's place while it steers, and for half a second after.
  - suppress: {by: avoid, of: runaway, hold_s: 0.5}
  # Collide halts the forward motion of level 1: wander and avoid fall silent (so avoid no
  # longer suppresses runaway), and level 0 has the robot: runaway turns it, or collide stops it.
  - inhibit: {by: collide, of: wander, hold_s: 0.3}
  - inhibit: {by: collide, of: avoid, hold_s: 0.3}

backend: {type: sim, arena: ../../sims/open.yaml}
