# Formula Student acceleration event: 75 m straight from a standing start
# (FS Rules D 5.1: start line to finish line 75 m).
name: acceleration
description: "FS acceleration event: 75 m straight, standing start"
source: "Formula Student Rules, acceleration event (75 m)"
closed: false
start: standing
segments:
  - {name: S1, type: straight, length_m: 75.0}
