# The swarm's arena: 30 swarmers placed at random (seeded) in a 6 m room with one lamp lit
# at a time, a few buckets and rocks. Run it: subsume run --arena examples/07_swarm/swarm.yaml
name: swarm
description: Thirty swarmers, four lamps, four buckets; the lit lamp moves on when reached.
size_m: [6.0, 6.0]
lamps:
  - {position_m: [4.8, 4.8]}
  - {position_m: [1.2, 4.8]}
  - {position_m: [4.8, 1.2]}
  - {position_m: [1.2, 1.2]}
next_lamp: sequential
buckets:
  - {position_m: [3.0, 4.2]}
  - {position_m: [3.0, 1.8]}
  - {position_m: [1.8, 3.0]}
  - {position_m: [4.2, 3.0]}
rocks:
  - {position_m: [2.2, 2.2], radius_m: 0.1}
  - {position_m: [3.8, 3.8], radius_m: 0.1}
robots:
  - {file: swarm_robot.yaml, count: 30}
placement: {clearance_m: 0.05, attempts: 200, robot_height_m: 0.15}
