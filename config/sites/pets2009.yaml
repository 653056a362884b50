# The PETS 2009 S2 site (University of Reading, Whiteknights campus).
# The PETS calibration's world frame is a local ground plane (z = 0) in millimetres; the
# site frame is that plane in metres. Its placement in the British National Grid below is
# approximate (the campus, to ~100 m) and its axes are assumed to align with grid east/north:
# the dataset does not publish either. Map positions of this demo are therefore indicative.
name: PETS 2009 S2 (Reading, Whiteknights)
crs_epsg: 27700
origin: [473600.0, 171600.0, 60.0]
notes: Local PETS ground plane; origin and grid alignment approximate (not published by the dataset).
