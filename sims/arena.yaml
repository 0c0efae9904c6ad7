# The default arena, after the seed's: a walled floor about 3 m square with four bulbs, lit one
# at a time; tall buckets the robot must never touch; low rocks it can get stuck on.
# Coordinates in metres from the south-west corner, x east, y north; headings in degrees
# counter-clockwise from east. Every key is a field of subsume.schema.arena.ArenaConfig.
name: seed
description: >-
  Close to the 2003 robot's arena: four lamps near the corners, five buckets in a loose ring
  round the start, four rocks near the walls.
plugins: []
size_m: [3.0, 3.0]
# Low walls: the rangefinders, mounted 0.30 m up, look over them, so the robot finds the
# walls by bumping into them (slip recovery), as the seed's robot did.
wall_height_m: 0.15
# Ambient light in calibrated units: what the light sensors read with no lamp in view.
ambient: 0.15
# Buckets taller than a bulb block its light.
shadows: true
# Bulbs 0.25 m up on stands with small solid bases; the bases are low obstacles.
lamps:
  - {position_m: [2.55, 2.55]}
  - {position_m: [0.45, 2.55]}
  - {position_m: [0.45, 0.45]}
  - {position_m: [2.55, 0.45]}
first_lamp: 0
# Once the lit bulb is reached, the next lamp in the list lights.
next_lamp: sequential
# The robot's centre within this distance of the lamp's centre reaches the bulb.
reach_radius_m: 0.25
# Round buckets, 0.40 m tall (the rangefinders see them), 0.30 m across. The gaps between
# neighbours are all at least 0.6 m, and no lamp is within 0.5 m of a bucket's edge.
buckets:
  - {position_m: [1.35, 2.35]}
  - {position_m: [0.65, 1.60]}
  - {position_m: [1.15, 0.72]}
  - {position_m: [2.05, 0.95]}
  - {position_m: [2.28, 1.90]}
# Rocks: 0.06 m tall, under the rangefinders and immovable. Touching one stalls the robot.
rocks:
  - {position_m: [1.75, 2.78], radius_m: 0.08}
  - {position_m: [2.72, 1.40], shape: box, size_m: [0.30, 0.12], angle_deg: 70}
  - {position_m: [0.25, 1.05], radius_m: 0.10}
  - {position_m: [1.70, 0.25], shape: box, size_m: [0.20, 0.14], angle_deg: 15}
# No interior walls: the four outer walls are the only ones.
walls: []
# The robot starts in the middle of the ring of buckets, facing north.
# No tape on this floor (line sensors read the bare floor).
tape: []
floor_reflectance: 0.8
start: {x_m: 1.5, y_m: 1.5, heading_deg: 90}
# The same arena every run; only the sensor noise and the behaviours' choices change with
# the seed.
randomise: {positions_m: 0.0, start_heading: false}
# Runs end at their duration; set a number here to end once that many bulbs are reached.
# What a run here scores: bulbs reached, bucket contacts, stuck and trapped
# (subsume.missions.lamps).
mission: {type: lamps, trapped_radius_m: 0.35, trapped_after_s: 60.0}
end_after_bulbs: null
# The robots a team run places here (none: run a robot file in it with --arena), and how
# the placement finds room for those without a pose (docs/multi-robot.md).
robots: []
placement: {clearance_m: 0.05, attempts: 200, robot_height_m: 0.4}
