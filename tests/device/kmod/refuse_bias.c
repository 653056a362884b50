// SPDX-License-Identifier: GPL-2.0
/*
 * A test module for the device tests (tests/device/run_gpiosim_test.sh): makes one GPIO chip
 * refuse the pull-up bias, as pin controllers do for pins they cannot pull, so that the
 * appliance's retry without bias runs against the kernel's own request path.
 *
 * gpio-sim accepts every bias, and gpiolib treats a chip without bias support (set_config
 * answering -ENOTSUPP) as success; only a chip whose set_config fails with another error
 * refuses the request. This module finds the chip labelled `label` and wraps its set_config:
 * pull-up is answered -EINVAL, everything else goes to the driver. Unloading restores it.
 */
#include <linux/gpio/driver.h>
#include <linux/module.h>
#include <linux/pinctrl/pinconf-generic.h>
#include <linux/string.h>

static char *label = "livemap-no-pull";
module_param(label, charp, 0444);
MODULE_PARM_DESC(label, "label of the GPIO chip that refuses pull-up");

static struct gpio_chip *chip;
static int (*driver_set_config)(struct gpio_chip *gc, unsigned int offset, unsigned long config);

static int refusing_set_config(struct gpio_chip *gc, unsigned int offset, unsigned long config)
{
	if (pinconf_to_config_param(config) == PIN_CONFIG_BIAS_PULL_UP)
		return -EINVAL;
	return driver_set_config ? driver_set_config(gc, offset, config) : -ENOTSUPP;
}

static int match_label(struct gpio_chip *gc, void *data)
{
	return gc->label && strcmp(gc->label, data) == 0;
}

static int __init refuse_bias_init(void)
{
	chip = gpiochip_find(label, match_label);
	if (!chip) {
		pr_err("refuse_bias: no GPIO chip labelled \"%s\"\n", label);
		return -ENODEV;
	}
	driver_set_config = chip->set_config;
	chip->set_config = refusing_set_config;
	pr_info("refuse_bias: \"%s\" refuses pull-up\n", label);
	return 0;
}

static void __exit refuse_bias_exit(void)
{
	if (chip)
		chip->set_config = driver_set_config;
}

module_init(refuse_bias_init);
module_exit(refuse_bias_exit);
MODULE_DESCRIPTION("livemap device tests: a GPIO chip that refuses pull-up");
MODULE_LICENSE("GPL");
