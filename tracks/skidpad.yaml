# Formula Student skidpad: one timed lap of one circle at its centre-line radius.
# Rules geometry: inner circle diameter 15.25 m, track width 3.0 m, so the
# centre line is at r = 15.25/2 + 3.0/2 = 9.125 m; one lap is 2π·9.125 = 57.334 m.
name: skidpad
description: "FS skidpad: one lap of the circle at its centre-line radius 9.125 m, flying"
source: "Formula Student Rules skidpad geometry (15.25 m inner diameter, 3 m wide)"
closed: true
start: flying
segments:
  - {name: C1, type: arc, radius_m: 9.125, length_m: 57.33406593, turn: right}
