# PETS 2009 S2.L1 View_001: a fixed elevated campus camera, 768x576, pedestrians.
#
# Calibration transcribed from ../shared/data/video/pets2009-s2l1/View_001.xml (Tsai model,
# crowdbotp/OpenTraj datasets/PETS-2009/data/calibration/):
#   Geometry dpx = 5.1273271277e-03 mm, dpy = 4.65e-03 mm; Intrinsic focal f = 5.5549183034 mm,
#   kappa1 = 5.1113043639e-03 mm^-2, Cx = 324.22149053, Cy = 282.56650051, sx = 1.0937855397;
#   Extrinsic T = (828.73214225, -3175.4796051, 35469.298547) mm,
#             R = (2.0405458695, -0.89337703748, -0.43056124791) rad.
# Conversion to this pinhole + Brown-Conrady form:
#   fx = sx * f / dpx, fy = f / dpy, (cx, cy) = (Cx, Cy);
#   Tsai undistorts as x_u = x_d (1 + a r_d^2) with a = kappa1 f^2 on normalised coordinates;
#   its series inverse x_d = x_u (1 - a r_u^2 + 3 a^2 r_u^4 - 12 a^3 r_u^6) gives k1, k2, k3
#   (truncation error below 0.05 px at the image corners);
#   R = Rz(rz) Ry(ry) Rx(rx) as in Tsai's code, t = T / 1000 (metres).
# The camera centre is then at (-28.94, -19.53, 7.07) m in the site frame.
id: pets-view001
board: x86-generic
role: street
calibration_source: PETS 2009 View_001.xml (Tsai), via crowdbotp/OpenTraj; converted as described in this file
site: ../sites/pets2009.yaml
source:
  kind: file
  uri: /usr/share/doc/opencv-doc/examples/data/vtest.avi   # Debian package opencv-doc
  fps_override: 7          # shot at about 7 fps although the AVI header says 10
  loop: true
  real_time: true
image:
  width: 768
  height: 576
intrinsics:
  fx: 1185.0013005118
  fy: 1194.6060867527
  cx: 324.22149053
  cy: 282.56650051
  skew: 0
distortion:
  k1: -0.1577201186
  k2: 0.0746269074
  k3: -0.0470806588
  p1: 0
  p2: 0
cam_from_site:
  rotation: [ 0.569578671428, -0.820312352693, -0.051650567017,
             -0.261607765988, -0.121356256702, -0.957514509412,
              0.779192860483,  0.558892031593, -0.283722017462]
  translation_m: [0.82873214225, -3.1754796051, 35.469298547]
dsm: ""                    # no DSM for this site: the ground plane z = 0
# The campus road as this camera sees it, cut at the lamp post (image column 400); polygons
# are the image corners (0,190) (400,215) (400,305) (0,262) and (400,215) (768,290) (768,480)
# (400,305) put on the ground plane. Ids are segments of ../sites/pets2009-roads.geojson.
segments:
  - id: campus-road-west
    polygon: [[-5.59, 9.41], [-3.74, -3.95], [-10.16, -7.85], [-11.44, 2.50]]
  - id: campus-road-east
    polygon: [[-3.74, -3.95], [-6.22, -13.96], [-14.48, -16.15], [-10.16, -7.85]]
# Across the road at the lamp post; walking east (into campus-road-east) is positive. It
# gives campus-road-east a direct count instead of N·v/d.
count_lines:
  - id: lamp-post
    segment: campus-road-east
    line: [[-3.74, -3.95], [-10.16, -7.85]]
# The best of the detectors scored on the PETS dev frames (CLEAR MOT at IoU 0.5, see
# edge/tracking/README.md): Yolo-Fastest's person-only network at 640x480, the image's own
# 4:3 shape (walkers here are 25-45 px wide; at 320x320 they shrink below what it finds).
# Boxes down to 0.1 are kept for the tracker's second round (tracking.low_score).
detector:
  kind: dnn
  model: ../../../shared/data/models/yolo-fastest/yolo-fastest-1.1_body.weights
  model_config: ../../../shared/data/models/yolo-fastest/yolo-fastest-1.1_body.cfg
  class_names: ../../../shared/data/models/yolo-fastest/body.names
  input_width: 640
  input_height: 480
  confidence: 0.1
  nms_iou: 0.45
  min_box_area_px: 300
  # The crossroads and the roads off it, up to the hedge: the far footpath beyond the lawn
  # (walkers under 30 px tall, not measured by any segment) is outside.
  roi_polygon: [[0, 165], [320, 115], [768, 100], [768, 576], [0, 576]]
tracking:
  high_score: 0.5
  low_score: 0.1
background:
  working_width: 384
measure:
  window_s: 60
  object_state_hz: 5
georef:
  max_range_m: 500
  cache_dir: /var/lib/livemap/cache
health:
  period_s: 1.0
dds:
  domain_id: 0
  config: ../dds/loopback.xml
log_level: info
