# A small x86-64 box (or the development machine) with a USB (UVC) camera or an IP camera.
name: x86-generic
description: x86-64 mini PC with a USB camera through V4L2, or an RTSP IP camera
capture: v4l2
format: auto
device: /dev/video0
status_led:    {}          # no GPIO header: the state is in the log and EdgeHealth only
tamper_switch: {}
illuminator:   {}
thermal_zone: /sys/class/thermal/thermal_zone0/temp
cpu_quota_percent: 200
memory_max_mb: 2048
working_width: 384
detector: motion
notes: Thermal zone 0 is the package sensor on most Intel and AMD boards; check /sys/class/thermal/*/type.
