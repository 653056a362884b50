# An all-sky camera of the WSISEG kind (ASC100, fisheye, 480x450 stills), placed on the
# PETS 2009 campus site for the demo. The image circle was measured from WSISEG's
# mask_cam.png (centroid and half the bounding box): livemap-edge sky fits the same from
# --valid-mask. Images come as stills from a directory, one every 5 s.
id: sky-campus
board: x86-generic
role: sky
calibration_source: image circle measured from ../shared/data/sky/wsiseg/mask_cam.png; orientation assumed north-up
site: ../sites/pets2009.yaml
source:
  kind: images
  uri: /var/lib/livemap/sky-images     # the demo points this at ../shared/data/sky/wsiseg/images
  fps_override: 0.2
  loop: true
  real_time: true
image:
  width: 480
  height: 450
sky:
  projection: fisheye
  centre_px: [234.4, 225.9]
  radius_px: [219.0, 205.5]
  max_zenith_deg: 90
  azimuth_of_up_deg: 0
  east_is_left: true
  classifier: auto           # sky.model, else the forest this build trained on WSISEG, else the fixed threshold
  model: ""
  position_in_site: [40, 60]
  cloud_base_m: 1500
  analysis_period_s: 5
  window_s: 60
  # The demo replays WSISEG stills: separate skies, not a time sequence, so no cloud motion
  # is measured between them (a real camera keeps the default, true).
  motion: false
health:
  period_s: 1.0
outbox:
  dir: /var/lib/livemap/outbox
dds:
  domain_id: 0
  config: ../dds/loopback.xml
log_level: info
