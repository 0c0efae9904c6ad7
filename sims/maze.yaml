# Four rooms for the wall follower (robots/wallfollower.yaml): a 4 m x 3 m floor split by a
# cross of interior walls, with a 0.6 m doorway in each arm of the cross. The walls are
# 0.30 m tall, so rangefinders mounted lower (0.12 m on the wall follower) see them.
# Coordinates in metres from the south-west corner, x east, y north; headings in degrees
# counter-clockwise from east. Every key is a field of subsume.schema.arena.ArenaConfig.
#
#   y=3 +-------------------+-------------------+
#       |                   |                   |
#       |        NW        2.6                  |
#       |                   door      NE        |
#       |                  2.0                  |
#   1.5 +----+ door +-------+-------+ door +----+
#       |   0.6    1.2      |      2.8    3.4   |
#       |        SW        1.1                  |
#       |                   door      SE        |
#       |  start           0.5                  |
#     0 +-------------------+-------------------+
#       0                   2                   4
name: maze
description: Four rooms joined by four doorways, one bucket and two rocks.
plugins: []
size_m: [4.0, 3.0]
# Tall outer walls too: the rangefinders must see every wall to follow it.
wall_height_m: 0.30
ambient: 0.15
shadows: true
# The wall follower has no light sensors; the one lamp marks the NE room, and its low base is
# one more thing the bumper finds.
lamps:
  - {position_m: [3.5, 2.5]}
first_lamp: 0
next_lamp: sequential
reach_radius_m: 0.25
# A tall bucket in the SE room: the rangefinders see it, so avoidance turns away from it.
buckets:
  - {position_m: [3.0, 0.75]}
# Low rocks, under the rangefinders: only the bumper finds them.
rocks:
  - {position_m: [1.0, 2.3], radius_m: 0.08}
  - {position_m: [3.0, 2.0], shape: box, size_m: [0.25, 0.10], angle_deg: 30}
# The cross: each arm is two segments with a doorway between them.
walls:
  - {from_m: [2.0, 0.0], to_m: [2.0, 0.5]}
  - {from_m: [2.0, 1.1], to_m: [2.0, 1.5]}
  - {from_m: [2.0, 1.5], to_m: [2.0, 2.0]}
  - {from_m: [2.0, 2.6], to_m: [2.0, 3.0]}
  - {from_m: [0.0, 1.5], to_m: [0.6, 1.5]}
  - {from_m: [1.2, 1.5], to_m: [2.0, 1.5]}
  - {from_m: [2.0, 1.5], to_m: [2.8, 1.5]}
  - {from_m: [3.4, 1.5], to_m: [4.0, 1.5]}
# In the SW room; each seed starts at its own heading.
# No tape on this floor (line sensors read the bare floor).
tape: []
floor_reflectance: 0.8
start: {x_m: 0.5, y_m: 0.5, heading_deg: 45}
randomise: {positions_m: 0.0, start_heading: true}
# What a run here scores: the four rooms either side of the cross of walls, and the
# share of the floor's 0.25 m cells entered (subsume.missions.explore).
mission:
  type: explore
  rooms:
    - {name: SW, from_m: [0.0, 0.0], to_m: [2.0, 1.5]}
    - {name: SE, from_m: [2.0, 0.0], to_m: [4.0, 1.5]}
    - {name: NW, from_m: [0.0, 1.5], to_m: [2.0, 3.0]}
    - {name: NE, from_m: [2.0, 1.5], to_m: [4.0, 3.0]}
  cell_m: 0.25
  stall_radius_m: 0.15
  stall_after_s: 10.0
end_after_bulbs: null
# The robots a team run places here (none: run a robot file in it with --arena), and how
# the placement finds room for those without a pose (docs/multi-robot.md).
robots: []
placement: {clearance_m: 0.05, attempts: 200, robot_height_m: 0.4}
