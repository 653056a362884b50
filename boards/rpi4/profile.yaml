# Raspberry Pi 4 Model B (4 GB or more) with a CSI camera module (libcamera).
name: rpi4
description: Raspberry Pi 4 Model B, CSI camera module through libcamera
capture: libcamera
format: auto
device: ""                 # the first camera libcamera lists (`cam --list`)
# 40-pin header, BCM numbering as the Raspberry Pi device tree names the lines (gpioinfo):
status_led:    {chip: gpiochip0, line: GPIO17}   # pin 11, LED through a 330 Ω resistor
tamper_switch: {chip: gpiochip0, line: GPIO27}   # pin 13, door switch to GND: shut holds it low, open lets the pull-up raise it
illuminator:   {chip: gpiochip0, line: GPIO22}   # pin 15, driving the IR lamp's MOSFET gate
thermal_zone: /sys/class/thermal/thermal_zone0/temp
cpu_quota_percent: 300     # of 4 cores: one left for the system and the outbox
memory_max_mb: 1024
working_width: 384
detector: motion
notes: Line names from the Raspberry Pi device tree (gpio-line-names); confirm with gpioinfo on the unit.
