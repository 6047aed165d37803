"""Hardware backends of the driver: ``sim`` (rod_sim's raw topics) and ``serial`` (the I/O board).

The interface is :class:`tentacle_driver.backends.base.Backend`; the ROS-free serial backend is in
:mod:`tentacle_driver.backends.serial_port`, the sim backend (needs rclpy) in
:mod:`tentacle_driver.backends.sim`.
"""
