# A robot whose cruise layer comes from the third-party package subsume-wiggle, by the short
# name its entry point registers: install the package first
# (pip install -e examples/03_thirdparty_package).
robot: wiggler
description: Weaves across the arena; turns away from buckets; gets itself unstuck.

sensors:
  range: {kind: rangefinder, count: 2, angles_deg: [30, -30], mount_height_m: 0.30}
  encoder: {kind: wheel_encoder}

motor:
  rate_hz: 20
  moves:
    arc_left:      [0.4, 0.8]
    arc_right:     [0.8, 0.4]
    spin_left:     [-0.6, 0.6]
    spin_right:    [0.6, -0.6]
    back_arc_left: [0.0, -0.8]

behaviours:
  - name: avoid
    type: proximity_avoid
    priority: 30
    inputs: {range: range}
  - name: unstick
    type: slip_recovery
    priority: 20
    inputs: {encoder: encoder, drive: motor}
  - name: weave
    type: wiggle              # the entry point of subsume-wiggle; or subsume_wiggle:Wiggle
    priority: 10
    params: {period_s: 1.5}

backend: {type: sim, arena: ../../sims/arena.yaml}
