# linefollower: a small robot that follows a taped course and goes round what stands on it.
# Four behaviours, strict priority: detour (sonar) > follow the line > wander.
# Its mission, measured by tests/integration/test_linefollower_mission.py in sims/course.yaml:
# laps of the course, most of the time on the line, no collisions.
robot: linefollower
description: Follows a black tape line; a sonar sends it round obstacles and back onto the line.

body:
  radius_m: 0.08
  wheel_base_m: 0.12
  mass_kg: 0.6
  max_speed_m_s: 0.30
  max_force_n: 6.0

sensors:
  # Seven downward reflectance sensors 12 mm apart, just behind the front edge (element 0 is
  # the rightmost): the 19 mm tape is always under one or two of them.
  line: {kind: line, count: 7, spacing_m: 0.012, setback_m: 0.01, rate_hz: 20}
  # One ultrasonic transducer on the front edge, low enough to hear rocks, 30 degrees wide.
  sonar: {kind: sonar, count: 1, cone_deg: 30, rays: 7, max_m: 1.5, mount_height_m: 0.05, rate_hz: 15}
  # Encoders on both powered wheels: the detour steers by the heading they integrate.
  odometry: {kind: odometry, ticks_per_m: 1000, rate_hz: 20}

motor:
  rate_hz: 20
  moves:
    forward:    [0.6, 0.6]
    spin_left:  [-0.5, 0.5]
    spin_right: [0.5, -0.5]

behaviours:
  - name: detour
    type: obstacle_detour
    priority: 30
    inputs: {range: sonar, line: line, odometry: odometry}
    params: {threshold_m: 0.25, clear_m: 0.40, away: right, arc_power: [0.45, 0.6], return_deg: 45}
  - name: follow_line
    type: line_follow
    priority: 20
    inputs: {line: line}
    params: {cruise_power: 0.6, gain: 0.5, slow_down: 0.5, search_s: 1.5}
  - name: wander
    type: random_walk
    priority: 10
    params: {forward_s: [1.0, 3.0], spin_s: [0.3, 1.0]}

backend: {type: sim, arena: ../sims/course.yaml}
