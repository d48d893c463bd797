# Formula Bharat 2020 endurance track, slalom replaced by a straight, as printed in
# the paper's Fig. 9 table (Team Ojaswat): 'actual radius (m)' and 'actual length (m)'
# columns, i.e. the CAD sketch scaled by 2.6477. Turn directions are not in the table.
name: fb2020_endurance
description: "Formula Bharat 2020 endurance lap without slaloms, 26 segments, 1000 m"
source: "Team Ojaswat 2020 paper, Fig. 9 (shared/seed/000_84cc62a8bf886a73.txt)"
closed: true
start: flying
segments:
  - {name: S1, type: straight, length_m: 410.5337}
  - {name: C1, type: arc, radius_m: 8.59614, length_m: 10.73762}
  - {name: C2, type: arc, radius_m: 52.65325, length_m: 51.53907}
  - {name: C3, type: arc, radius_m: 14.38985, length_m: 23.55629}
  - {name: C4, type: arc, radius_m: 10.06912, length_m: 12.40322}
  - {name: S2, type: straight, length_m: 95.18828}
  - {name: C5, type: arc, radius_m: 18.71436, length_m: 10.31461}
  - {name: C6, type: arc, radius_m: 7.523511, length_m: 12.2106}
  - {name: C7, type: arc, radius_m: 17.57374, length_m: 22.56676}
  - {name: S3, type: straight, length_m: 45.53386}
  - {name: C8, type: arc, radius_m: 19.99849, length_m: 15.73819}
  - {name: C9, type: arc, radius_m: 34.0031, length_m: 21.69808}
  - {name: S4, type: straight, length_m: 29.03275}
  - {name: C10, type: arc, radius_m: 53.94116, length_m: 39.06409}
  - {name: S5, type: straight, length_m: 59.11546}
  - {name: C11, type: arc, radius_m: 23.70737, length_m: 16.67107}
  - {name: C12, type: arc, radius_m: 21.05223, length_m: 22.42701}
  - {name: C13, type: arc, radius_m: 3.032821, length_m: 9.661215}
  - {name: C14, type: arc, radius_m: 5.302716, length_m: 8.985157}
  - {name: C15, type: arc, radius_m: 8.154247, length_m: 8.014503}
  - {name: C16, type: arc, radius_m: 19.88141, length_m: 23.59784}
  - {name: C17, type: arc, radius_m: 8.28266, length_m: 10.11444}
  - {name: C18, type: arc, radius_m: 5.604865, length_m: 8.259999}
  - {name: C19, type: arc, radius_m: 5.1868, length_m: 8.547041}
  - {name: C20, type: arc, radius_m: 12.34656, length_m: 11.04355}
  - {name: C21, type: arc, radius_m: 3.909053, length_m: 13.44563}
