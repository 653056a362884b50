# The road-traffic clips of bgslibrary's dataset (video02.avi, video03.avi): fixed highway
# CCTV of unpublished location. Each camera's site frame is its own road frame, calibrated
# from what the image shows (see the camera files): x across the road, y along it away from
# the camera, metres on a flat ground plane. The placement in a national grid is nominal:
# map positions of these cameras are indicative only.
name: bgslibrary highway CCTV (location not published)
crs_epsg: 2154
origin: [652000.0, 6862000.0, 0.0]
notes: Road frame of each camera; the Lambert-93 origin is nominal (the dataset states no location).
