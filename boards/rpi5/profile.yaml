# Raspberry Pi 5 with a CSI camera module (libcamera). The 40-pin header sits on the RP1
# chip: gpiochip4 on kernels before 6.6.45, gpiochip0 since; libgpiod finds the chip by its
# label "pinctrl-rp1" on both.
name: rpi5
description: Raspberry Pi 5, CSI camera module through libcamera
capture: libcamera
format: auto
device: ""
status_led:    {chip: pinctrl-rp1, line: GPIO17}
tamper_switch: {chip: pinctrl-rp1, line: GPIO27}   # door switch to GND: open door = high (pull-up)
illuminator:   {chip: pinctrl-rp1, line: GPIO22}
thermal_zone: /sys/class/thermal/thermal_zone0/temp
cpu_quota_percent: 300
memory_max_mb: 1536
working_width: 480
detector: motion
notes: Same header wiring as rpi4 (pins 11, 13, 15). The chip is given by label because its number changed between kernels.
