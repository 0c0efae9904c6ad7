# A big open floor: 6 m square, few obstacles, lamps far apart. Light is faint across it, so
# this arena tests the search (random walk) more than the avoidance.
# Coordinates in metres from the south-west corner; headings counter-clockwise from east.
name: open
description: A 6 m square with four lamps, three buckets and two rocks, shuffled per seed.
plugins: []
size_m: [6.0, 6.0]
wall_height_m: 0.15
ambient: 0.15
shadows: true
lamps:
  - {position_m: [5.0, 5.0]}
  - {position_m: [1.0, 5.0]}
  - {position_m: [5.0, 1.0]}
  - {position_m: [3.0, 3.0]}
first_lamp: 3
# After each bulb, a random other lamp lights (drawn from the run's seeded RNG).
next_lamp: random
reach_radius_m: 0.25
buckets:
  - {position_m: [2.0, 4.0]}
  - {position_m: [4.2, 2.2]}
  - {position_m: [2.2, 1.6]}
rocks:
  - {position_m: [4.0, 4.2], radius_m: 0.10}
  - {position_m: [1.2, 3.0], shape: box, size_m: [0.40, 0.15], angle_deg: 45}
# No interior walls: the four outer walls are the only ones.
walls: []
# No tape on this floor (line sensors read the bare floor).
tape: []
floor_reflectance: 0.8
start: {x_m: 0.5, y_m: 0.5, heading_deg: 45}
# Each seed moves every lamp, bucket and rock by up to 0.2 m and picks a start heading; the
# obstacles are far enough apart that no shuffle closes a passage.
randomise: {positions_m: 0.2, start_heading: true}
# What a run here scores: bulbs reached, bucket contacts, stuck and trapped
# (subsume.missions.lamps).
mission: {type: lamps, trapped_radius_m: 0.35, trapped_after_s: 60.0}
end_after_bulbs: null
# The robots a team run places here (none: run a robot file in it with --arena), and how
# the placement finds room for those without a pose (docs/multi-robot.md).
robots: []
placement: {clearance_m: 0.05, attempts: 200, robot_height_m: 0.4}
