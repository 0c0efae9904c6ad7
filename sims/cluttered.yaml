# A crowded arena: the default's 3 m square with eight buckets on a triangular grid and six
# rocks. Every gap between two buckets is still at least 0.64 m, so the robot (0.24 m across)
# can always get through, but it has to turn away from buckets far more often.
# Coordinates in metres from the south-west corner, x east, y north; headings in degrees
# counter-clockwise from east. Every key is a field of subsume.schema.arena.ArenaConfig.
name: cluttered
description: Eight buckets, six rocks and four lamps in a 3 m square.
plugins: []
size_m: [3.0, 3.0]
# Low walls, under the rangefinders.
wall_height_m: 0.15
ambient: 0.15
shadows: true
# Lamps sit in the grid's wider spaces, at least 0.69 m from every bucket's centre.
lamps:
  - {position_m: [0.35, 1.42]}
  - {position_m: [1.075, 2.75]}
  - {position_m: [2.025, 2.75]}
  - {position_m: [2.72, 1.42]}
first_lamp: 0
# After each bulb, the nearest lamp not yet lit in this round lights.
next_lamp: nearest
reach_radius_m: 0.25
# Three rows, 0.95 m apart along a row, the middle row offset by half of that.
buckets:
  - {position_m: [0.6, 0.6]}
  - {position_m: [1.55, 0.6]}
  - {position_m: [2.5, 0.6]}
  - {position_m: [1.075, 1.42]}
  - {position_m: [2.025, 1.42]}
  - {position_m: [0.6, 2.24]}
  - {position_m: [1.55, 2.24]}
  - {position_m: [2.5, 2.24]}
# Two rocks sit in the open triangles between buckets, where the robot drives; the others
# lie in corners.
rocks:
  - {position_m: [0.2, 0.2], radius_m: 0.08}
  - {position_m: [2.82, 0.18], shape: box, size_m: [0.25, 0.12], angle_deg: 45}
  - {position_m: [0.15, 2.8], radius_m: 0.08}
  - {position_m: [2.85, 2.8], radius_m: 0.08}
  - {position_m: [1.075, 0.873], radius_m: 0.06}
  - {position_m: [2.025, 1.967], radius_m: 0.06}
# No interior walls: the four outer walls are the only ones.
walls: []
# Between the two left buckets of the bottom row, facing north.
# No tape on this floor (line sensors read the bare floor).
tape: []
floor_reflectance: 0.8
start: {x_m: 1.075, y_m: 0.25, heading_deg: 90}
randomise: {positions_m: 0.0, start_heading: false}
# What a run here scores: bulbs reached, bucket contacts, stuck and trapped
# (subsume.missions.lamps).
mission: {type: lamps, trapped_radius_m: 0.35, trapped_after_s: 60.0}
end_after_bulbs: null
# The robots a team run places here (none: run a robot file in it with --arena), and how
# the placement finds room for those without a pose (docs/multi-robot.md).
robots: []
placement: {clearance_m: 0.05, attempts: 200, robot_height_m: 0.4}
