# NVIDIA Jetson Orin Nano developer kit, USB (UVC) or CSI camera through V4L2.
name: jetson-orin-nano
description: NVIDIA Jetson Orin Nano developer kit, camera through V4L2
capture: v4l2
format: auto
device: /dev/video0
# 40-pin header on the tegra234 main GPIO controller; line names follow the pinmux
# (PQ.05 is pin 29, PQ.06 pin 31, PG.06 pin 15 on the developer kit carrier).
status_led:    {chip: tegra234-gpio, line: PQ.05}
tamper_switch: {chip: tegra234-gpio, line: PQ.06}   # door switch to GND: open door = high (pull-up)
illuminator:   {chip: tegra234-gpio, line: PG.06}
thermal_zone: /sys/class/thermal/thermal_zone0/temp
cpu_quota_percent: 400     # of 6 cores
memory_max_mb: 2048
working_width: 480
detector: dnn              # the CPU runs Yolo-Fastest at ~30 fps; give detector.model in the camera config
notes: Line names and pins vary between JetPack releases and carrier boards; confirm with gpioinfo on the unit.
